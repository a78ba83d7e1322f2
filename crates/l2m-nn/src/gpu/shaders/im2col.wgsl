// im2col for images n0 .. n0 + nb: col[nl][ci * KH * KW + ky * KW + kx][oy * OW + ox]
// = x[n0 + nl][ci][oy * SH + ky - PH][ox * SW + kx - PW], zero outside the image.

struct Params {
    c: u32, h: u32, w: u32, oh: u32,
    ow: u32, kh: u32, kw: u32, sh: u32,
    sw: u32, ph: u32, pw: u32, n0: u32,
    total: u32, pad0: u32, pad1: u32, pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> col: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.total) {
        return;
    }
    let ohw = p.oh * p.ow;
    let kk = p.kh * p.kw;
    let ckk = p.c * kk;
    let pix = idx % ohw;
    let t = idx / ohw;
    let row = t % ckk;
    let nl = t / ckk;
    let ox = pix % p.ow;
    let oy = pix / p.ow;
    let kx = row % p.kw;
    let ky = (row / p.kw) % p.kh;
    let ci = row / kk;
    let iy = i32(oy * p.sh + ky) - i32(p.ph);
    let ix = i32(ox * p.sw + kx) - i32(p.pw);
    var v = 0.0;
    if (iy >= 0 && iy < i32(p.h) && ix >= 0 && ix < i32(p.w)) {
        v = x[((p.n0 + nl) * p.c + ci) * p.h * p.w + u32(iy) * p.w + u32(ix)];
    }
    col[idx] = v;
}
