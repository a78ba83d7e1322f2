// The transpose of im2col as a gather: each input pixel of images n0 .. n0 + nb sums
// the column entries that read it, in (ky, kx) order, so no atomics are needed.

struct Params {
    c: u32, h: u32, w: u32, oh: u32,
    ow: u32, kh: u32, kw: u32, sh: u32,
    sw: u32, ph: u32, pw: u32, n0: u32,
    total: u32, pad0: u32, pad1: u32, pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> col: array<f32>;
@group(0) @binding(2) var<storage, read_write> dx: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.total) {
        return;
    }
    let hw = p.h * p.w;
    let ix = idx % p.w;
    let iy = (idx / p.w) % p.h;
    let ci = (idx / hw) % p.c;
    let nl = idx / (hw * p.c);
    let ohw = p.oh * p.ow;
    let ckk = p.c * p.kh * p.kw;
    var sum = 0.0;
    for (var ky = 0u; ky < p.kh; ky = ky + 1u) {
        let ty = i32(iy + p.ph) - i32(ky);
        if (ty < 0 || (u32(ty) % p.sh) != 0u) {
            continue;
        }
        let oy = u32(ty) / p.sh;
        if (oy >= p.oh) {
            continue;
        }
        for (var kx = 0u; kx < p.kw; kx = kx + 1u) {
            let tx = i32(ix + p.pw) - i32(kx);
            if (tx < 0 || (u32(tx) % p.sw) != 0u) {
                continue;
            }
            let ox = u32(tx) / p.sw;
            if (ox >= p.ow) {
                continue;
            }
            let row = (ci * p.kh + ky) * p.kw + kx;
            sum = sum + col[(nl * ckk + row) * ohw + oy * p.ow + ox];
        }
    }
    dx[p.n0 * p.c * hw + idx] = sum;
}
