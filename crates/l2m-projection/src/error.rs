//! Typed errors of the projection functions.

/// What can go wrong when projecting images into egocentric crops.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProjectionError {
    /// The depth image does not have the camera's size or is not one channel.
    #[error(
        "depth image is {width}x{height} with {channels} channel(s), but the camera expects \
         {expected_width}x{expected_height} with 1 channel"
    )]
    DepthShape {
        /// Depth image width, pixels.
        width: usize,
        /// Depth image height, pixels.
        height: usize,
        /// Depth image channels.
        channels: usize,
        /// Camera width, pixels.
        expected_width: usize,
        /// Camera height, pixels.
        expected_height: usize,
    },
    /// A camera model or an image that does not fit its camera.
    #[error("{what}: {detail}")]
    Camera {
        /// Which camera or image.
        what: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// An image with no pixels.
    #[error("{what} image is empty ({width}x{height}); expected at least 1x1")]
    EmptyImage {
        /// Which input ("depth", "label", "class-probability").
        what: &'static str,
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
    },
    /// The label image has more than one channel.
    #[error("label image has {channels} channels per pixel; expected 1 (class indices)")]
    LabelChannels {
        /// Channels found.
        channels: usize,
    },
    /// A label is not a class index.
    #[error(
        "label image pixel (u={u}, v={v}) holds {label}; expected a class index below {classes}"
    )]
    LabelOutOfRange {
        /// Column.
        u: usize,
        /// Row.
        v: usize,
        /// The offending value.
        label: u32,
        /// Number of classes.
        classes: usize,
    },
    /// The per-pixel class-probability buffer has the wrong length.
    #[error(
        "class-probability image has {len} values; expected classes x height x width = \
         {classes} x {height} x {width} = {expected} (channel-major)"
    )]
    ProbabilityShape {
        /// Values given.
        len: usize,
        /// Classes declared.
        classes: usize,
        /// Width declared.
        width: usize,
        /// Height declared.
        height: usize,
        /// `classes * height * width`.
        expected: usize,
    },
    /// A class probability is NaN or infinite.
    #[error(
        "class-probability image: value at class {class}, pixel (u={u}, v={v}) is {value}; expected a finite number"
    )]
    NonFiniteProbability {
        /// Class channel.
        class: usize,
        /// Column.
        u: usize,
        /// Row.
        v: usize,
        /// The value.
        value: f32,
    },
    /// The world map's data does not match its `GridSpec`.
    #[error("world top-down map is {rows}x{cols} but its GridSpec says {spec_rows}x{spec_cols}")]
    WorldShape {
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
        /// Spec rows.
        spec_rows: usize,
        /// Spec columns.
        spec_cols: usize,
    },
    /// A parameter is out of its valid range.
    #[error("invalid parameter `{name}` = {value}: {expected}")]
    InvalidParameter {
        /// Field name.
        name: &'static str,
        /// Value given.
        value: f32,
        /// What is expected.
        expected: &'static str,
    },
}
