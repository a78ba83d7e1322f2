// Batch-norm train statistics per channel over N x HW: mean, biased variance (two
// passes: mean first, then the mean of squared deviations). When update_running is
// 1, also running_mean <- (1 - m) running_mean + m mean and
// running_var <- (1 - m) running_var + m var * count / (count - 1) (unbiased).
// One workgroup per channel, fixed-order tree reduction: deterministic.

struct Params {
    n: u32, c: u32, hw: u32, update_running: u32,
    momentum: f32, pad0: u32, pad1: u32, pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> mean: array<f32>;
@group(0) @binding(3) var<storage, read_write> var_out: array<f32>;
@group(0) @binding(4) var<storage, read_write> running_mean: array<f32>;
@group(0) @binding(5) var<storage, read_write> running_var: array<f32>;

var<workgroup> part: array<f32, 256>;

fn tree(li: u32) {
    workgroupBarrier();
    for (var off = 128u; off > 0u; off = off >> 1u) {
        if (li < off) {
            part[li] = part[li] + part[li + off];
        }
        workgroupBarrier();
    }
}

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let ch = wid.y * nwg.x + wid.x;
    let valid = ch < p.c;
    let count = f32(p.n * p.hw);
    var s = 0.0;
    if (valid) {
        for (var n = 0u; n < p.n; n = n + 1u) {
            let base = (n * p.c + ch) * p.hw;
            for (var j = li; j < p.hw; j = j + 256u) {
                s = s + x[base + j];
            }
        }
    }
    part[li] = s;
    tree(li);
    let mu = part[0] / count;
    workgroupBarrier();
    var q = 0.0;
    if (valid) {
        for (var n = 0u; n < p.n; n = n + 1u) {
            let base = (n * p.c + ch) * p.hw;
            for (var j = li; j < p.hw; j = j + 256u) {
                let d = x[base + j] - mu;
                q = q + d * d;
            }
        }
    }
    part[li] = q;
    tree(li);
    if (li == 0u && valid) {
        let v = part[0] / count;
        mean[ch] = mu;
        var_out[ch] = v;
        if (p.update_running == 1u) {
            let m = p.momentum;
            running_mean[ch] = (1.0 - m) * running_mean[ch] + m * mu;
            running_var[ch] = (1.0 - m) * running_var[ch] + m * v * count / (count - 1.0);
        }
    }
}
