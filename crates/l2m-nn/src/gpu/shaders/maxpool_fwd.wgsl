// Max pooling with -inf padding. Each output scans its window in row-major order and
// keeps the first maximum (strict >), as PyTorch's CPU kernel; NaN wins. The arg-max
// is stored as the flat index iy * W + ix within the input plane.

struct Params {
    planes: u32, h: u32, w: u32, oh: u32,
    ow: u32, k: u32, s: u32, pd: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<storage, read_write> arg: array<u32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.planes * p.oh * p.ow) {
        return;
    }
    let ox = idx % p.ow;
    let oy = (idx / p.ow) % p.oh;
    let plane = idx / (p.ow * p.oh);
    let base = plane * p.h * p.w;
    let y0 = i32(oy * p.s) - i32(p.pd);
    let x0 = i32(ox * p.s) - i32(p.pd);
    let ys = u32(max(y0, 0));
    let xs = u32(max(x0, 0));
    let ye = u32(min(y0 + i32(p.k), i32(p.h)));
    let xe = u32(min(x0 + i32(p.k), i32(p.w)));
    var best = x[base + ys * p.w + xs];
    var best_i = ys * p.w + xs;
    for (var iy = ys; iy < ye; iy = iy + 1u) {
        for (var ix = xs; ix < xe; ix = ix + 1u) {
            let v = x[base + iy * p.w + ix];
            if (v > best || v != v) {
                best = v;
                best_i = iy * p.w + ix;
            }
            if (best != best) {
                break;
            }
        }
        if (best != best) {
            break;
        }
    }
    y[idx] = best;
    arg[idx] = best_i;
}
