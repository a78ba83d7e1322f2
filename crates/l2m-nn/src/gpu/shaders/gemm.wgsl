// Tiled GEMM: C[z] = alpha * sum_r op(A[z, r]) * op(B[z, r]) + beta * C[z] (+ bias per row).
// op(A) is M x K, op(B) is K x N. A (16 ROWS) x 64 output tile per workgroup of 16 x 16
// threads, each thread owning a ROWS x 4 block (rows ly + 16 i, cols lx + 16 j); K is
// walked in slices of 16 staged in workgroup memory. The reduce loop over r (used
// for the conv weight gradient, summing over images) runs in a fixed order, so the
// result is deterministic.

override TRANS_A: bool = false;
override TRANS_B: bool = false;
// 16-row blocks per output tile (1, 2 or 4): the tile is 16 ROWS x 64, each
// thread owning ROWS x 4 outputs. A GEMM of few rows (a convolution with few
// output channels) takes 1 or 2 and computes no rows past M.
override ROWS: u32 = 4u;

struct Params {
    m: u32, n: u32, k: u32, reduce: u32,
    a_off: u32, lda: u32, a_zs: u32, a_rs: u32,
    b_off: u32, ldb: u32, b_zs: u32, b_rs: u32,
    c_off: u32, ldc: u32, c_zs: u32, bias_mode: u32,
    alpha: f32, beta: f32, bias_off: u32, pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> c: array<f32>;

const BM: u32 = 64u;
const BN: u32 = 64u;
const BK: u32 = 16u;

var<workgroup> tile_a: array<f32, 1024>; // [BK][BM]
var<workgroup> tile_b: array<f32, 1024>; // [BK][BN]

fn load_a(base: u32, row: u32, col: u32) -> f32 {
    if (row >= p.m || col >= p.k) {
        return 0.0;
    }
    if (TRANS_A) {
        return a[base + col * p.lda + row];
    }
    return a[base + row * p.lda + col];
}

fn load_b(base: u32, row: u32, col: u32) -> f32 {
    if (row >= p.k || col >= p.n) {
        return 0.0;
    }
    if (TRANS_B) {
        return b[base + col * p.ldb + row];
    }
    return b[base + row * p.ldb + col];
}

@compute @workgroup_size(16, 16, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let z = wid.z;
    let bm = 16u * ROWS;
    let row0 = wid.y * bm;
    let col0 = wid.x * BN;
    let tid = lid.y * 16u + lid.x;
    var acc0 = vec4<f32>(0.0);
    var acc1 = vec4<f32>(0.0);
    var acc2 = vec4<f32>(0.0);
    var acc3 = vec4<f32>(0.0);
    for (var r = 0u; r < p.reduce; r = r + 1u) {
        let abase = p.a_off + z * p.a_zs + r * p.a_rs;
        let bbase = p.b_off + z * p.b_zs + r * p.b_rs;
        for (var k0 = 0u; k0 < p.k; k0 = k0 + BK) {
            for (var i = 0u; i < ROWS; i = i + 1u) {
                let e = tid + i * 256u;
                var mm: u32;
                var ka: u32;
                if (TRANS_A) {
                    mm = e % bm;
                    ka = e / bm;
                } else {
                    ka = e % BK;
                    mm = e / BK;
                }
                tile_a[ka * BM + mm] = load_a(abase, row0 + mm, k0 + ka);
            }
            for (var i = 0u; i < 4u; i = i + 1u) {
                let e = tid + i * 256u;
                var nn: u32;
                var kb: u32;
                if (TRANS_B) {
                    kb = e % BK;
                    nn = e / BK;
                } else {
                    nn = e % BN;
                    kb = e / BN;
                }
                tile_b[kb * BN + nn] = load_b(bbase, k0 + kb, col0 + nn);
            }
            workgroupBarrier();
            for (var kk = 0u; kk < BK; kk = kk + 1u) {
                let ta = kk * BM + lid.y;
                let tb = kk * BN + lid.x;
                let bv = vec4<f32>(tile_b[tb], tile_b[tb + 16u], tile_b[tb + 32u], tile_b[tb + 48u]);
                acc0 = fma(vec4<f32>(tile_a[ta]), bv, acc0);
                if (ROWS > 1u) {
                    acc1 = fma(vec4<f32>(tile_a[ta + 16u]), bv, acc1);
                }
                if (ROWS > 2u) {
                    acc2 = fma(vec4<f32>(tile_a[ta + 32u]), bv, acc2);
                    acc3 = fma(vec4<f32>(tile_a[ta + 48u]), bv, acc3);
                }
            }
            workgroupBarrier();
        }
    }
    for (var i = 0u; i < ROWS; i = i + 1u) {
        let row = row0 + lid.y + 16u * i;
        if (row >= p.m) {
            continue;
        }
        var acc: vec4<f32>;
        switch i {
            case 0u: { acc = acc0; }
            case 1u: { acc = acc1; }
            case 2u: { acc = acc2; }
            default: { acc = acc3; }
        }
        var add = 0.0;
        if (p.bias_mode == 1u) {
            add = bias[p.bias_off + row];
        }
        for (var j = 0u; j < 4u; j = j + 1u) {
            let col = col0 + lid.x + 16u * j;
            if (col < p.n) {
                let ci = p.c_off + z * p.c_zs + row * p.ldc + col;
                var v = p.alpha * acc[j] + add;
                if (p.beta != 0.0) {
                    v = v + p.beta * c[ci];
                }
                c[ci] = v;
            }
        }
    }
}
