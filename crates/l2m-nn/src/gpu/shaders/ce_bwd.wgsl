// Softmax cross-entropy backward, one thread per position:
// dlogits[n, c, s] = dloss * w_t * (softmax(z)_c - [c == t]) / total_weight,
// zero at ignored positions.

struct Params {
    n: u32, c: u32, s: u32, has_weight: u32,
    has_ignore: u32, ignore_index: i32, pad0: u32, pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> logits: array<f32>;
@group(0) @binding(2) var<storage, read> tgt: array<i32>;
@group(0) @binding(3) var<storage, read> weight: array<f32>;
@group(0) @binding(4) var<storage, read> total: array<f32>;
@group(0) @binding(5) var<storage, read> dloss: array<f32>;
@group(0) @binding(6) var<storage, read_write> dlogits: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.n * p.s) {
        return;
    }
    let sp = idx % p.s;
    let n = idx / p.s;
    let base = n * p.c * p.s + sp;
    let t = tgt[idx];
    if (p.has_ignore == 1u && t == p.ignore_index) {
        for (var c = 0u; c < p.c; c = c + 1u) {
            dlogits[base + c * p.s] = 0.0;
        }
        return;
    }
    var w = 1.0;
    if (p.has_weight == 1u && t >= 0 && u32(t) < p.c) {
        w = weight[u32(t)];
    }
    let scale = dloss[0] * w / total[0];
    var mx = logits[base];
    for (var c = 1u; c < p.c; c = c + 1u) {
        mx = max(mx, logits[base + c * p.s]);
    }
    var se = 0.0;
    for (var c = 0u; c < p.c; c = c + 1u) {
        se = se + exp(logits[base + c * p.s] - mx);
    }
    for (var c = 0u; c < p.c; c = c + 1u) {
        var g = exp(logits[base + c * p.s] - mx) / se;
        if (i32(c) == t) {
            g = g - 1.0;
        }
        dlogits[base + c * p.s] = scale * g;
    }
}
