// Bilinear x2 upsampling backward (align_corners=True) as a gather: each input element
// sums dy over the outputs that read it, with the forward's weights recomputed
// exactly as the forward does (exact integer split of the source coordinate). Output o reads input j only for o in [2j - 3, 2j + 3],
// so a window of [2j - 4, 2j + 5] per axis is scanned; no atomics, deterministic.

struct Params {
    planes: u32, h: u32, w: u32, pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> dy: array<f32>;
@group(0) @binding(2) var<storage, read_write> dx: array<f32>;

// Weight with which output o (of 2n) reads input j (of n).
fn weight(o: u32, j: u32, n: u32) -> f32 {
    if (n <= 1u) {
        return 1.0;
    }
    let num = o * (n - 1u);
    let den = 2u * n - 1u;
    let i0 = min(num / den, n - 1u);
    let i1 = min(i0 + 1u, n - 1u);
    let w = f32(num - i0 * den) / f32(den);
    var r = 0.0;
    if (i0 == j) {
        r = r + (1.0 - w);
    }
    if (i1 == j) {
        r = r + w;
    }
    return r;
}

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.planes * p.h * p.w) {
        return;
    }
    let ix = idx % p.w;
    let iy = (idx / p.w) % p.h;
    let plane = idx / (p.w * p.h);
    let oh = 2u * p.h;
    let ow = 2u * p.w;
    let obase = plane * oh * ow;
    let y_lo = u32(max(i32(2u * iy) - 4, 0));
    let y_hi = min(2u * iy + 6u, oh);
    let x_lo = u32(max(i32(2u * ix) - 4, 0));
    let x_hi = min(2u * ix + 6u, ow);
    var sum = 0.0;
    for (var oy = y_lo; oy < y_hi; oy = oy + 1u) {
        let wy = weight(oy, iy, p.h);
        if (wy == 0.0) {
            continue;
        }
        var row = 0.0;
        for (var ox = x_lo; ox < x_hi; ox = ox + 1u) {
            let wx = weight(ox, ix, p.w);
            if (wx != 0.0) {
                row = row + wx * dy[obase + oy * ow + ox];
            }
        }
        sum = sum + wy * row;
    }
    dx[idx] = sum;
}
