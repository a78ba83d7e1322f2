//! Typed errors of the global map.

/// What can go wrong when registering or cutting maps.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// A crop or layer buffer does not have `channels * size * size` values.
    #[error(
        "{what}: buffer has {len} values; expected channels x size x size = \
         {channels} x {size} x {size} = {expected} (channel-major)"
    )]
    Shape {
        /// Which buffer ("occupancy crop", "semantic crop", "layer", ...).
        what: &'static str,
        /// Values given.
        len: usize,
        /// Channels expected.
        channels: usize,
        /// Side expected.
        size: usize,
        /// `channels * size * size`.
        expected: usize,
    },
    /// A value is NaN, infinite or negative where a probability or variance
    /// is expected.
    #[error(
        "{what}: value {value} at channel {channel}, cell ({row}, {col}); expected a finite number >= 0"
    )]
    InvalidValue {
        /// Which buffer.
        what: &'static str,
        /// Channel.
        channel: usize,
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// The value.
        value: f32,
    },
    /// A channel index beyond the layer's channels.
    #[error("channel {channel} requested from the {layer} layer, which has {channels} channels")]
    ChannelOutOfRange {
        /// Layer name.
        layer: &'static str,
        /// Requested channel.
        channel: usize,
        /// Channels in the layer.
        channels: usize,
    },
    /// An invalid configuration value.
    #[error("invalid map configuration `{field}`: {expected}")]
    InvalidConfig {
        /// Field name.
        field: &'static str,
        /// What is expected.
        expected: &'static str,
    },
}

pub(crate) fn check_buffer(
    what: &'static str,
    data: &[f32],
    channels: usize,
    size: usize,
) -> Result<(), MapError> {
    let expected = channels * size * size;
    if data.len() != expected {
        return Err(MapError::Shape {
            what,
            len: data.len(),
            channels,
            size,
            expected,
        });
    }
    if let Some(i) = data.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
        let plane = size * size;
        return Err(MapError::InvalidValue {
            what,
            channel: i / plane,
            row: (i % plane) / size,
            col: i % size,
            value: data[i],
        });
    }
    Ok(())
}
