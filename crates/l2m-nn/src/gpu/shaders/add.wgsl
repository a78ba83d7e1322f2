// Elementwise sum: c = a + b; with RELU, c = max(a + b, 0) (a residual block's
// add + ReLU in one pass).

override RELU: bool = false;

struct Params {
    len: u32, pad0: u32, pad1: u32, pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> c: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.len) {
        return;
    }
    let v = a[idx] + b[idx];
    if (RELU) {
        c[idx] = max(v, 0.0);
    } else {
        c[idx] = v;
    }
}
