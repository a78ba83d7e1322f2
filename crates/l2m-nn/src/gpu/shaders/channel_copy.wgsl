// Copies channels [src_c0, src_c0 + copy_c) of src (N x src_c x HW) to channels
// [dst_c0, dst_c0 + copy_c) of dst (N x dst_c x HW): one half of a channel concat,
// or one part of its split (the concat backward).

struct Params {
    n: u32, hw: u32, src_c: u32, dst_c: u32,
    src_c0: u32, dst_c0: u32, copy_c: u32, total: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.total) {
        return;
    }
    let j = idx % p.hw;
    let c = (idx / p.hw) % p.copy_c;
    let n = idx / (p.hw * p.copy_c);
    dst[(n * p.dst_c + p.dst_c0 + c) * p.hw + j] = src[(n * p.src_c + p.src_c0 + c) * p.hw + j];
}
