// In-place accumulation: dst += src (gradient accumulation).

struct Params {
    len: u32, pad0: u32, pad1: u32, pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.len) {
        return;
    }
    dst[idx] = dst[idx] + src[idx];
}
