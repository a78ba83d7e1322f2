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
    /// A windowed crop whose window leaves the crop or whose values do not
    /// fill the window.
    #[error(
        "{what}: window of {rows} x {cols} cells at ({row0}, {col0}) with {len} values in a \
         {size} x {size} crop; expected the window inside the crop and \
         {channels} x {rows} x {cols} values"
    )]
    Window {
        /// Which buffer.
        what: &'static str,
        /// First row of the window.
        row0: usize,
        /// First column of the window.
        col0: usize,
        /// Window rows.
        rows: usize,
        /// Window columns.
        cols: usize,
        /// Crop side.
        size: usize,
        /// Channels expected.
        channels: usize,
        /// Values given.
        len: usize,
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

/// Checks a windowed crop: `channels` channels, the window inside the crop,
/// its values and the fill finite and >= 0 (cells are named in crop
/// coordinates).
pub(crate) fn check_windowed(
    what: &'static str,
    crop: &l2m_core::WindowedCrop,
    channels: usize,
) -> Result<(), MapError> {
    if crop.channels != channels || !crop.is_consistent() {
        return Err(MapError::Window {
            what,
            row0: crop.row0,
            col0: crop.col0,
            rows: crop.rows,
            cols: crop.cols,
            size: crop.grid.size,
            channels,
            len: crop.data.len(),
        });
    }
    let bad = |v: f32| !(v.is_finite() && v >= 0.0);
    // A bad fill is reported at the first cell outside the window (a
    // window over the whole crop leaves the fill unused).
    let g = crop.grid.size;
    let outside = if crop.rows == 0 || crop.cols == 0 || crop.row0 > 0 || crop.col0 > 0 {
        Some((0, 0))
    } else if crop.rows < g {
        Some((crop.rows, 0))
    } else if crop.cols < g {
        Some((0, crop.cols))
    } else {
        None
    };
    if let Some((row, col)) = outside.filter(|_| bad(crop.fill)) {
        return Err(MapError::InvalidValue {
            what,
            channel: 0,
            row,
            col,
            value: crop.fill,
        });
    }
    if let Some(i) = crop.data.iter().position(|&v| bad(v)) {
        let area = crop.window_area();
        return Err(MapError::InvalidValue {
            what,
            channel: i / area,
            row: crop.row0 + (i % area) / crop.cols,
            col: crop.col0 + i % crop.cols,
            value: crop.data[i],
        });
    }
    Ok(())
}
