// A batch norm's running statistic in place:
// running <- (1 - momentum) running + momentum * factor * batch
// (factor 1 for the mean, count / (count - 1) for the unbiased variance).

struct Params {
    len: u32, momentum: f32, factor: f32, pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> batch: array<f32>;
@group(0) @binding(2) var<storage, read_write> running: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.len) {
        return;
    }
    let m = p.momentum;
    running[idx] = (1.0 - m) * running[idx] + m * batch[idx] * p.factor;
}
