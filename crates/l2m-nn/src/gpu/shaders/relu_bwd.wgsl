// ReLU backward: dx = dy where x > 0, else 0 (the derivative at x = 0 is 0). The
// ReLU output may be passed instead of x: y > 0 exactly where x > 0.

struct Params {
    len: u32, pad0: u32, pad1: u32, pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> dy: array<f32>;
@group(0) @binding(3) var<storage, read_write> dx: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.len) {
        return;
    }
    var g = 0.0;
    if (x[idx] > 0.0) {
        g = dy[idx];
    }
    dx[idx] = g;
}
