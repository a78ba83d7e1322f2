// Cross-entropy mean: sums part[0..P) (weighted losses) and part[P..2P) (weights) in
// one workgroup with a fixed-order tree, writes loss = sum_loss / sum_weight and the
// total weight (kept for the backward pass).

struct Params {
    count: u32, pad0: u32, pad1: u32, pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> part: array<f32>;
@group(0) @binding(2) var<storage, read_write> loss: array<f32>;
@group(0) @binding(3) var<storage, read_write> total: array<f32>;

var<workgroup> part_l: array<f32, 256>;
var<workgroup> part_w: array<f32, 256>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(local_invocation_index) li: u32) {
    var sl = 0.0;
    var sw = 0.0;
    for (var i = li; i < p.count; i = i + 256u) {
        sl = sl + part[i];
        sw = sw + part[p.count + i];
    }
    part_l[li] = sl;
    part_w[li] = sw;
    workgroupBarrier();
    for (var off = 128u; off > 0u; off = off >> 1u) {
        if (li < off) {
            part_l[li] = part_l[li] + part_l[li + off];
            part_w[li] = part_w[li] + part_w[li + off];
        }
        workgroupBarrier();
    }
    if (li == 0u) {
        loss[0] = part_l[0] / part_w[0];
        total[0] = part_w[0];
    }
}
