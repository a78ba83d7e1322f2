// Softmax cross-entropy, per position: logits are N x C x S (S = H W, or 1 for the
// (N, C) layout). For position (n, s) with target t: loss = lse(z) - z_t with a
// max-shifted log-sum-exp, weighted by weight[t] (1 without class weights); an
// ignored target (== ignore_index when has_ignore) gets weight 0. A target outside
// [0, C) that is not ignored yields NaN, so it cannot go unnoticed. Writes
// part[pos] = w * loss and part[P + pos] = w.

struct Params {
    n: u32, c: u32, s: u32, has_weight: u32,
    has_ignore: u32, ignore_index: i32, pad0: u32, pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> logits: array<f32>;
@group(0) @binding(2) var<storage, read> tgt: array<i32>;
@group(0) @binding(3) var<storage, read> weight: array<f32>;
@group(0) @binding(4) var<storage, read_write> part: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    let count = p.n * p.s;
    if (idx >= count) {
        return;
    }
    let sp = idx % p.s;
    let n = idx / p.s;
    let base = n * p.c * p.s + sp;
    let t = tgt[idx];
    if (p.has_ignore == 1u && t == p.ignore_index) {
        part[idx] = 0.0;
        part[count + idx] = 0.0;
        return;
    }
    if (t < 0 || u32(t) >= p.c) {
        let nan = bitcast<f32>(0x7fc00000u);
        part[idx] = nan;
        part[count + idx] = nan;
        return;
    }
    var mx = logits[base];
    for (var c = 1u; c < p.c; c = c + 1u) {
        mx = max(mx, logits[base + c * p.s]);
    }
    var se = 0.0;
    for (var c = 0u; c < p.c; c = c + 1u) {
        se = se + exp(logits[base + c * p.s] - mx);
    }
    let lse = mx + log(se);
    var w = 1.0;
    if (p.has_weight == 1u) {
        w = weight[u32(t)];
    }
    part[idx] = w * (lse - logits[base + u32(t) * p.s]);
    part[count + idx] = w;
}
