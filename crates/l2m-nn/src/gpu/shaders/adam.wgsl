// One Adam step in place (torch.optim.Adam, no amsgrad), with the L2 weight
// decay added to the gradient first (g <- g + wd p; wd = 0 for none):
// m <- b1 m + (1 - b1) g, v <- b2 v + (1 - b2) g^2,
// p <- p - step_size * m / (sqrt(v) / bc2_sqrt + eps), step_size = lr / (1 - b1^t),
// bc2_sqrt = sqrt(1 - b2^t); eps outside the square root.

struct Params {
    len: u32, step_size: f32, beta1: f32, beta2: f32,
    eps: f32, bc2_sqrt: f32, weight_decay: f32, pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> g: array<f32>;
@group(0) @binding(2) var<storage, read_write> param: array<f32>;
@group(0) @binding(3) var<storage, read_write> m: array<f32>;
@group(0) @binding(4) var<storage, read_write> v: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.len) {
        return;
    }
    let gi = g[idx] + p.weight_decay * param[idx];
    let mi = p.beta1 * m[idx] + (1.0 - p.beta1) * gi;
    let vi = p.beta2 * v[idx] + (1.0 - p.beta2) * gi * gi;
    m[idx] = mi;
    v[idx] = vi;
    let denom = sqrt(vi) / p.bc2_sqrt + p.eps;
    param[idx] = param[idx] - p.step_size * (mi / denom);
}
