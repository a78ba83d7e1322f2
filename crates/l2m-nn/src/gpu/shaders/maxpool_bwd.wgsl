// Max pooling backward as a gather: each input element sums dy over the windows that
// contain it and chose it as arg-max, in row-major window order (deterministic).

struct Params {
    planes: u32, h: u32, w: u32, oh: u32,
    ow: u32, k: u32, s: u32, pd: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> dy: array<f32>;
@group(0) @binding(2) var<storage, read> arg: array<u32>;
@group(0) @binding(3) var<storage, read_write> dx: array<f32>;

fn out_range(i: u32, n_out: u32) -> vec2<u32> {
    // Outputs o with o * s - pd <= i <= o * s - pd + k - 1.
    let hi = (i + p.pd) / p.s;
    var lo = 0u;
    if (i + p.pd + 1u > p.k) {
        lo = (i + p.pd + 1u - p.k + p.s - 1u) / p.s;
    }
    return vec2<u32>(lo, min(hi + 1u, n_out));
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
    let me = iy * p.w + ix;
    let ry = out_range(iy, p.oh);
    let rx = out_range(ix, p.ow);
    let obase = plane * p.oh * p.ow;
    var sum = 0.0;
    for (var oy = ry.x; oy < ry.y; oy = oy + 1u) {
        for (var ox = rx.x; ox < rx.y; ox = ox + 1u) {
            let o = obase + oy * p.ow + ox;
            if (arg[o] == me) {
                sum = sum + dy[o];
            }
        }
    }
    dx[idx] = sum;
}
