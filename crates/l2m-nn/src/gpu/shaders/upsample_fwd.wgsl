// Bilinear x2 upsampling, align_corners=True: output index i reads source coordinate
// u = i (n - 1) / (2n - 1) (u = 0 when n = 1), i0 = floor(u), i1 = min(i0 + 1, n - 1),
// w = u - i0; separable over H and W. The split of u into i0 and w is done in exact
// integer arithmetic, so w carries no rounding from a large coordinate.

struct Params {
    planes: u32, h: u32, w: u32, pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;

struct Tap {
    i0: u32,
    i1: u32,
    w: f32,
}

fn tap(o: u32, n: u32) -> Tap {
    var t: Tap;
    if (n <= 1u) {
        t.i0 = 0u;
        t.i1 = 0u;
        t.w = 0.0;
        return t;
    }
    // u = o (n - 1) / (2n - 1) split exactly into integer and fractional parts.
    let num = o * (n - 1u);
    let den = 2u * n - 1u;
    let i0 = min(num / den, n - 1u);
    t.i0 = i0;
    t.i1 = min(i0 + 1u, n - 1u);
    t.w = f32(num - i0 * den) / f32(den);
    return t;
}

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    let oh = 2u * p.h;
    let ow = 2u * p.w;
    if (idx >= p.planes * oh * ow) {
        return;
    }
    let ox = idx % ow;
    let oy = (idx / ow) % oh;
    let plane = idx / (ow * oh);
    let base = plane * p.h * p.w;
    let ty = tap(oy, p.h);
    let tx = tap(ox, p.w);
    let r0 = (1.0 - tx.w) * x[base + ty.i0 * p.w + tx.i0] + tx.w * x[base + ty.i0 * p.w + tx.i1];
    let r1 = (1.0 - tx.w) * x[base + ty.i1 * p.w + tx.i0] + tx.w * x[base + ty.i1 * p.w + tx.i1];
    y[idx] = (1.0 - ty.w) * r0 + ty.w * r1;
}
