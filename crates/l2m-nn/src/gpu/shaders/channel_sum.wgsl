// out[c] = sum over n, j of x[n][c][j] (x is N x C x HW). One workgroup per channel;
// each thread sums a fixed strided subset, then a fixed-shape tree in workgroup
// memory: deterministic.

struct Params {
    n: u32, c: u32, hw: u32, pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

var<workgroup> part: array<f32, 256>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let ch = wid.y * nwg.x + wid.x;
    var s = 0.0;
    if (ch < p.c) {
        for (var n = 0u; n < p.n; n = n + 1u) {
            let base = (n * p.c + ch) * p.hw;
            for (var j = li; j < p.hw; j = j + 256u) {
                s = s + x[base + j];
            }
        }
    }
    part[li] = s;
    workgroupBarrier();
    for (var off = 128u; off > 0u; off = off >> 1u) {
        if (li < off) {
            part[li] = part[li] + part[li + off];
        }
        workgroupBarrier();
    }
    if (li == 0u && ch < p.c) {
        out[ch] = part[0];
    }
}
