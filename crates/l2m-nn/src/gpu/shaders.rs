//! The embedded WGSL sources, one file per kernel.

/// A WGSL compute shader embedded at compile time.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Shader {
    /// File name under `gpu/shaders/`.
    pub name: &'static str,
    /// The WGSL source.
    pub source: &'static str,
}

macro_rules! shaders {
    ($($id:ident => $file:literal),* $(,)?) => {
        $(
            pub(crate) const $id: Shader = Shader {
                name: $file,
                source: include_str!(concat!("shaders/", $file)),
            };
        )*
        const ALL: &[Shader] = &[$($id),*];
    };
}

shaders! {
    ADAM => "adam.wgsl",
    ADD => "add.wgsl",
    ADD_ASSIGN => "add_assign.wgsl",
    BN_APPLY => "bn_apply.wgsl",
    BN_BWD_DX => "bn_bwd_dx.wgsl",
    BN_BWD_REDUCE => "bn_bwd_reduce.wgsl",
    BN_STATS => "bn_stats.wgsl",
    CE_BWD => "ce_bwd.wgsl",
    CE_FWD => "ce_fwd.wgsl",
    CE_REDUCE => "ce_reduce.wgsl",
    CHANNEL_COPY => "channel_copy.wgsl",
    CHANNEL_SUM => "channel_sum.wgsl",
    COL2IM => "col2im.wgsl",
    GEMM => "gemm.wgsl",
    IM2COL => "im2col.wgsl",
    MAXPOOL_BWD => "maxpool_bwd.wgsl",
    MAXPOOL_FWD => "maxpool_fwd.wgsl",
    RELU_BWD => "relu_bwd.wgsl",
    RELU_FWD => "relu_fwd.wgsl",
    RUNNING_UPDATE => "running_update.wgsl",
    SCALE => "scale.wgsl",
    UPSAMPLE_BWD => "upsample_bwd.wgsl",
    UPSAMPLE_FWD => "upsample_fwd.wgsl",
}

/// Every embedded kernel as `(file name, WGSL source)`, in file-name order, for
/// validation with naga and for tooling. The entry point of every kernel is `main`.
pub fn shader_sources() -> Vec<(&'static str, &'static str)> {
    ALL.iter().map(|s| (s.name, s.source)).collect()
}
