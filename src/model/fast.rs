//! The inference passes (E_VQ, local adjustment, synthesis codes) on the CPU without tensors.
//!
//! Composition scores hundreds of small forests whose trees share most of their subtrees; a
//! tensor per level and per operation costs far more than the arithmetic there. This pass
//! reads the model's live f32 weights in place, runs each network once per level as one
//! matrix product (the `gemm` crate, which candle's CPU matmul also uses) and computes every
//! distinct code once: nodes with the same subtree over the same boxes share their inner code,
//! nodes with the same parent code and sibling share their outer code. The nearest-codebook
//! search of a level is one product too, and its result serves both the snapping of the
//! parents and their E_VQ. The numbers agree with the tensor path ([`super::fold`]) to rounding.

use candle_core::{CpuStorage, DType, Device, Storage, Tensor};
use gemm::Parallelism;
use std::collections::HashMap;

use super::config::{Normalizer, BOX_SIZE, SYM_SIZE};
use super::plan::TreeRef;
use super::{nn, symparams, timing, Model};
use crate::structure::{Node, NodeId};

/// One dense layer `y = x W + b` borrowed from the model.
struct Layer<'a> {
    w: &'a [f32],
    b: &'a [f32],
    input: usize,
    output: usize,
}

/// A borrowed [`nn::Mlp`].
struct Mlp<'a> {
    layers: Vec<Layer<'a>>,
    tanh_out: bool,
}

/// The networks the inference passes use, and the codebook.
struct Nets<'a> {
    enc_box: Mlp<'a>,
    enc_adj: Mlp<'a>,
    enc_sym: Mlp<'a>,
    dec_root: Mlp<'a>,
    dec_left: Mlp<'a>,
    dec_right: Mlp<'a>,
    dec_sym: Mlp<'a>,
    dec_boxes: Mlp<'a>,
    dec_sym_params: Mlp<'a>,
    /// The corrector's box and symmetry nets, when the model has them.
    fix: Option<(Mlp<'a>, Mlp<'a>)>,
    book: &'a [f32],
    /// ||e||^2 of every entry.
    book_norms: Vec<f32>,
    entries: usize,
    dim: usize,
}

/// Whether the fast pass can run this model: f32 weights on the CPU and no ablation (the
/// ablations change the decoders' inputs; they take the tensor path).
pub(crate) fn applies(model: &Model) -> bool {
    let a = model.config.ablations;
    matches!(model.device(), Device::Cpu)
        && model.ps.dtype == DType::F32
        && !(a.no_vq || a.no_sibling_inner || a.concat_parent_inner || a.no_leaf_inner)
}

/// Runs `f` with the model's weights borrowed in place (`None` when a tensor is not a
/// contiguous f32 CPU tensor).
fn with_nets<R>(model: &Model, f: impl FnOnce(&Nets) -> R) -> Option<R> {
    let (enc, dec) = (&model.nets.enc, &model.nets.dec);
    let mut mlps: Vec<&nn::Mlp> = vec![
        &enc.boxes,
        &enc.adj,
        &enc.sym,
        &dec.root,
        &dec.adj_left,
        &dec.adj_right,
        &dec.sym,
        &dec.boxes,
        &dec.sym_params,
    ];
    if let Some(fix) = &model.nets.fix {
        mlps.push(&fix.boxes);
        mlps.push(&fix.syms);
    }
    let mut tensors: Vec<&Tensor> = Vec::new();
    for m in &mlps {
        for l in m.layers() {
            tensors.push(l.weight());
            tensors.push(l.bias());
        }
    }
    tensors.push(model.book.entries.as_tensor());
    let guards: Vec<_> = tensors.iter().map(|t| t.storage_and_layout()).collect();
    let mut slices = Vec::with_capacity(guards.len());
    for (g, layout) in &guards {
        let Storage::Cpu(CpuStorage::F32(v)) = &**g else {
            return None;
        };
        let (a, b) = layout.contiguous_offsets()?;
        slices.push(&v[a..b]);
    }
    let mut next = 0;
    let mut take = |m: &nn::Mlp| -> Mlp {
        let layers = m
            .layers()
            .iter()
            .map(|_| {
                let (w, b) = (slices[next], slices[next + 1]);
                next += 2;
                let output = b.len();
                Layer {
                    w,
                    b,
                    input: w.len() / output.max(1),
                    output,
                }
            })
            .collect();
        Mlp {
            layers,
            tanh_out: m.tanh_out(),
        }
    };
    let (enc_box, enc_adj, enc_sym) = (take(mlps[0]), take(mlps[1]), take(mlps[2]));
    let (dec_root, dec_left, dec_right, dec_sym) =
        (take(mlps[3]), take(mlps[4]), take(mlps[5]), take(mlps[6]));
    let (dec_boxes, dec_sym_params) = (take(mlps[7]), take(mlps[8]));
    let fix = (mlps.len() == 11).then(|| (take(mlps[9]), take(mlps[10])));
    let book = *slices.last()?;
    let (entries, dim) = (model.book.size, model.book.dim);
    if book.len() != entries * dim || entries == 0 {
        return None;
    }
    let book_norms = book
        .chunks_exact(dim)
        .map(|e| e.iter().map(|v| v * v).sum())
        .collect();
    let nets = Nets {
        enc_box,
        enc_adj,
        enc_sym,
        dec_root,
        dec_left,
        dec_right,
        dec_sym,
        dec_boxes,
        dec_sym_params,
        fix,
        book,
        book_norms,
        entries,
        dim,
    };
    Some(f(&nets))
}

/// `dst (m x n) += lhs (m x k) * rhs (k x n)`, all row-major.
/// `rhs` is the slice with its row and column strides.
fn matmul_acc(m: usize, n: usize, k: usize, dst: &mut [f32], lhs: &[f32], rhs: (&[f32], isize, isize)) {
    if m == 0 || n == 0 {
        return;
    }
    debug_assert!(dst.len() >= m * n && lhs.len() >= m * k);
    let (rhs, rhs_rs, rhs_cs) = rhs;
    // Threads only pay off for big products; the composition's are small.
    let threads = if m * n * k >= 1 << 22 {
        candle_core::utils::get_num_threads()
    } else {
        1
    };
    let parallelism = if threads > 1 {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    };
    // SAFETY: the slices hold the m x n, m x k and k x n matrices with the strides given
    // (checked above for dst and lhs; rhs comes from a layer or the codebook of those sizes).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            true,
            lhs.as_ptr(),
            1,
            k as isize,
            rhs.as_ptr(),
            rhs_cs,
            rhs_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// tanh of every element: a [13/6] rational approximation on [-7.9, 7.9] (beyond, f32 tanh
/// is +-1), within 5e-7 of tanh (libm: 3e-8) but vectorisable; libm's call per element
/// was most of the pass's time.
#[allow(clippy::excessive_precision)] // the published coefficients, as written there
fn tanh_in_place(v: &mut [f32]) {
    const CLAMP: f32 = 7.905_311;
    const A: [f32; 7] = [
        4.893_524_5e-3,
        6.372_619_3e-4,
        1.485_722_4e-5,
        5.122_297e-8,
        -8.604_671_5e-11,
        2.000_187_9e-13,
        -2.760_768_5e-16,
    ];
    const B: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347_1e-4, 1.198_258_4e-6];
    for x in v.iter_mut() {
        let small = x.abs() < 4e-4;
        let c = x.clamp(-CLAMP, CLAMP);
        let x2 = c * c;
        let mut p = A[6];
        for a in A[..6].iter().rev() {
            p = p * x2 + a;
        }
        let p = p * c;
        let q = ((B[3] * x2 + B[2]) * x2 + B[1]) * x2 + B[0];
        let t = p / q;
        *x = if small { *x } else { t };
    }
}

impl Mlp<'_> {
    fn input(&self) -> usize {
        self.layers[0].input
    }

    /// Applies the network to `m` rows of `x`.
    fn forward(&self, x: &[f32], m: usize) -> Vec<f32> {
        let last = self.layers.len() - 1;
        let mut h: Vec<f32> = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            let mut out = Vec::with_capacity(m * l.output);
            for _ in 0..m {
                out.extend_from_slice(l.b);
            }
            let src = if i == 0 { x } else { &h[..] };
            assert_eq!(src.len(), m * l.input, "layer input size");
            matmul_acc(m, l.output, l.input, &mut out, src, (l.w, l.output as isize, 1));
            if i < last || self.tanh_out {
                tanh_in_place(&mut out);
            }
            h = out;
        }
        h
    }
}

impl Nets<'_> {
    /// Nearest entry of each of the `m` rows of `z` (argmin ||e||^2 - 2 z.e, first on ties, as
    /// the tensor path) and the squared distance to it.
    fn nearest(&self, z: &[f32], m: usize) -> (Vec<u32>, Vec<f32>) {
        timing::vq_search(|| {
            let (k, d) = (self.entries, self.dim);
            let mut dots = vec![0.0f32; m * k];
            // rhs = E^T: row stride 1, column stride d.
            matmul_acc(m, k, d, &mut dots, z, (self.book, 1, d as isize));
            let mut idx = Vec::with_capacity(m);
            let mut err = Vec::with_capacity(m);
            for (r, row) in dots.chunks_exact(k).enumerate() {
                let mut best = 0;
                let mut val = row[0] * -2.0 + self.book_norms[0];
                for (j, (&dot, &e2)) in row.iter().zip(&self.book_norms).enumerate().skip(1) {
                    let v = dot * -2.0 + e2;
                    if val > v {
                        val = v;
                        best = j;
                    }
                }
                let e = &self.book[best * d..(best + 1) * d];
                let zr = &z[r * d..(r + 1) * d];
                err.push(zr.iter().zip(e).map(|(a, b)| (a - b) * (a - b)).sum());
                idx.push(best as u32);
            }
            (idx, err)
        })
    }

    fn entry(&self, i: u32) -> &[f32] {
        let d = self.dim;
        &self.book[i as usize * d..(i as usize + 1) * d]
    }
}

#[derive(Hash, PartialEq, Eq)]
enum UpKey {
    Leaf([u32; BOX_SIZE]),
    Adj(u32, u32),
    Sym(u32, [u32; SYM_SIZE]),
}

enum UpNode {
    Leaf([f32; BOX_SIZE]),
    Adj(u32, u32),
    Sym(u32, [f32; SYM_SIZE]),
}

#[derive(Hash, PartialEq, Eq, Clone, Copy)]
enum DownKey {
    /// From the root's inner code.
    Root(u32),
    /// Left child: parent outer row, right sibling's inner row.
    Left(u32, u32),
    /// Right child: parent outer row, left sibling's inner row.
    Right(u32, u32),
    /// Generator: parent outer row, the symmetry node's inner row (its parameters).
    Sym(u32, u32),
}

fn bits<const N: usize>(v: &[f32; N]) -> [u32; N] {
    v.map(f32::to_bits)
}

/// Distinct codes of a forest and where every node's codes are.
pub(crate) struct Pass {
    dim: usize,
    /// Inner codes, one row per distinct subtree.
    inner: Vec<f32>,
    /// Outer codes, one row per distinct context.
    outer: Vec<f32>,
    /// Nearest entry and E_VQ of the outer rows of internal nodes (`u32::MAX` elsewhere).
    snap: Vec<(u32, f32)>,
    /// Inner and outer row of every node of every tree (`u32::MAX` when unreachable).
    node_inner: Vec<Vec<u32>>,
    node_outer: Vec<Vec<u32>>,
    /// The normalised input numbers of the leaf and symmetry inner rows (the corrector's
    /// input).
    leaf_params: HashMap<u32, [f32; BOX_SIZE]>,
    sym_params: HashMap<u32, [f32; SYM_SIZE]>,
}

impl Pass {
    /// Encodes and decodes the forest; parents are snapped to the codebook when `snap`.
    fn run(nets: &Nets, forest: &[TreeRef], norm: &Normalizer, snap: bool) -> Pass {
        let d = nets.dim;
        // Bottom-up structure: distinct subtrees by height.
        let mut up_ids: HashMap<UpKey, u32> = HashMap::new();
        let mut up_nodes: Vec<UpNode> = Vec::new();
        let mut heights: Vec<u32> = Vec::new();
        let mut node_inner = Vec::with_capacity(forest.len());
        let mut sym_params = HashMap::new();
        let mut leaf_params = HashMap::new();
        for tree in forest {
            let h = tree.hierarchy;
            let mut ids = vec![u32::MAX; h.nodes.len()];
            for id in h.post_order() {
                let (key, node, height) = match &h.nodes[id] {
                    Node::Leaf { part } => {
                        let p = norm.norm_box(&tree.boxes[*part].to_params().map(|v| v as f32));
                        (UpKey::Leaf(bits(&p)), UpNode::Leaf(p), 0)
                    }
                    Node::Adj { left, right } => {
                        let (l, r) = (ids[*left], ids[*right]);
                        let ht = 1 + heights[l as usize].max(heights[r as usize]);
                        (UpKey::Adj(l, r), UpNode::Adj(l, r), ht)
                    }
                    Node::Sym { child, .. } => {
                        let c = ids[*child];
                        let p = symparams::encode(h, tree.boxes, id).expect("a symmetry node");
                        let p = norm.norm_sym(&p);
                        (
                            UpKey::Sym(c, bits(&p)),
                            UpNode::Sym(c, p),
                            1 + heights[c as usize],
                        )
                    }
                };
                let next = up_nodes.len() as u32;
                let row = *up_ids.entry(key).or_insert_with(|| {
                    match &node {
                        UpNode::Sym(_, p) => {
                            sym_params.insert(next, *p);
                        }
                        UpNode::Leaf(p) => {
                            leaf_params.insert(next, *p);
                        }
                        UpNode::Adj(..) => {}
                    }
                    up_nodes.push(node);
                    heights.push(height);
                    next
                });
                ids[id] = row;
            }
            node_inner.push(ids);
        }
        let inner = encode(nets, &up_nodes, &heights);

        // Top-down structure: distinct contexts by depth.
        let mut down_ids: HashMap<DownKey, u32> = HashMap::new();
        let mut down_keys: Vec<DownKey> = Vec::new();
        let mut depth_of: Vec<u32> = Vec::new();
        let mut internal: Vec<bool> = Vec::new();
        let mut node_outer = Vec::with_capacity(forest.len());
        for (t, tree) in forest.iter().enumerate() {
            let h = tree.hierarchy;
            let ups = &node_inner[t];
            let mut ids = vec![u32::MAX; h.nodes.len()];
            let mut stack = vec![(h.root, DownKey::Root(ups[h.root]), 0u32)];
            while let Some((id, key, depth)) = stack.pop() {
                let next = down_keys.len() as u32;
                let row = *down_ids.entry(key).or_insert_with(|| {
                    down_keys.push(key);
                    depth_of.push(depth);
                    internal.push(false);
                    next
                });
                ids[id] = row;
                match h.nodes[id] {
                    Node::Leaf { .. } => {}
                    Node::Adj { left, right } => {
                        internal[row as usize] = true;
                        stack.push((left, DownKey::Left(row, ups[right]), depth + 1));
                        stack.push((right, DownKey::Right(row, ups[left]), depth + 1));
                    }
                    Node::Sym { child, .. } => {
                        internal[row as usize] = true;
                        stack.push((child, DownKey::Sym(row, ups[id]), depth + 1));
                    }
                }
            }
            node_outer.push(ids);
        }
        let max_depth = depth_of.iter().copied().max().map_or(0, |v| v as usize + 1);
        let mut by_depth: Vec<Vec<u32>> = vec![Vec::new(); max_depth];
        for (row, &dp) in depth_of.iter().enumerate() {
            by_depth[dp as usize].push(row as u32);
        }
        let mut outer = vec![0.0f32; down_keys.len() * d];
        let mut snapped = vec![(u32::MAX, 0.0f32); down_keys.len()];
        let row_of = |r: u32| r as usize * d..(r as usize + 1) * d;
        for level in &by_depth {
            // Decode this depth from the level above (already snapped).
            let (mut roots, mut lefts, mut rights, mut syms) = (vec![], vec![], vec![], vec![]);
            for &r in level {
                match down_keys[r as usize] {
                    DownKey::Root(_) => roots.push(r),
                    DownKey::Left(..) => lefts.push(r),
                    DownKey::Right(..) => rights.push(r),
                    DownKey::Sym(..) => syms.push(r),
                }
            }
            let parent = |p: u32, buf: &mut Vec<f32>, outer: &[f32]| {
                if snap {
                    buf.extend_from_slice(nets.entry(snapped[p as usize].0));
                } else {
                    buf.extend_from_slice(&outer[row_of(p)]);
                }
            };
            let run = |rows: &[u32], net: &Mlp, outer: &mut Vec<f32>| {
                if rows.is_empty() {
                    return;
                }
                let mut x = Vec::with_capacity(rows.len() * net.input());
                for &r in rows {
                    match down_keys[r as usize] {
                        DownKey::Root(i) => x.extend_from_slice(&inner[row_of(i)]),
                        DownKey::Left(p, s) | DownKey::Right(p, s) => {
                            parent(p, &mut x, outer);
                            x.extend_from_slice(&inner[row_of(s)]);
                        }
                        DownKey::Sym(p, s) => {
                            parent(p, &mut x, outer);
                            x.extend_from_slice(&sym_params[&s]);
                        }
                    }
                }
                let y = net.forward(&x, rows.len());
                for (&r, v) in rows.iter().zip(y.chunks_exact(d)) {
                    outer[row_of(r)].copy_from_slice(v);
                }
            };
            run(&roots, &nets.dec_root, &mut outer);
            run(&lefts, &nets.dec_left, &mut outer);
            run(&rights, &nets.dec_right, &mut outer);
            run(&syms, &nets.dec_sym, &mut outer);
            // One codebook search for the internal nodes of this depth.
            let to_snap: Vec<u32> = level.iter().copied().filter(|&r| internal[r as usize]).collect();
            if !to_snap.is_empty() {
                let mut z = Vec::with_capacity(to_snap.len() * d);
                for &r in &to_snap {
                    z.extend_from_slice(&outer[row_of(r)]);
                }
                let (idx, err) = nets.nearest(&z, to_snap.len());
                for ((&r, i), e) in to_snap.iter().zip(idx).zip(err) {
                    snapped[r as usize] = (i, e);
                }
            }
        }
        Pass {
            dim: d,
            inner,
            outer,
            snap: snapped,
            node_inner,
            node_outer,
            leaf_params,
            sym_params,
        }
    }

    fn inner_row(&self, r: u32) -> &[f32] {
        &self.inner[r as usize * self.dim..(r as usize + 1) * self.dim]
    }

    fn outer_row(&self, r: u32) -> &[f32] {
        &self.outer[r as usize * self.dim..(r as usize + 1) * self.dim]
    }
}

/// Inner codes of the distinct subtrees: the leaves at once, then each height.
fn encode(nets: &Nets, nodes: &[UpNode], heights: &[u32]) -> Vec<f32> {
    let d = nets.dim;
    let mut inner = vec![0.0f32; nodes.len() * d];
    let max_h = heights.iter().copied().max().unwrap_or(0) as usize;
    let mut by_height: Vec<(Vec<u32>, Vec<u32>)> = vec![(Vec::new(), Vec::new()); max_h + 1];
    for (i, n) in nodes.iter().enumerate() {
        let b = &mut by_height[heights[i] as usize];
        match n {
            UpNode::Sym(..) => b.1.push(i as u32),
            _ => b.0.push(i as u32),
        }
    }
    let scatter = |inner: &mut Vec<f32>, rows: &[u32], y: &[f32]| {
        for (&r, v) in rows.iter().zip(y.chunks_exact(d)) {
            inner[r as usize * d..(r as usize + 1) * d].copy_from_slice(v);
        }
    };
    for (h, (plain, syms)) in by_height.iter().enumerate() {
        if !plain.is_empty() {
            let net = if h == 0 { &nets.enc_box } else { &nets.enc_adj };
            let mut x = Vec::with_capacity(plain.len() * net.input());
            for &r in plain {
                match &nodes[r as usize] {
                    UpNode::Leaf(p) => x.extend_from_slice(p),
                    UpNode::Adj(l, rr) => {
                        x.extend_from_slice(&inner[*l as usize * d..(*l as usize + 1) * d]);
                        x.extend_from_slice(&inner[*rr as usize * d..(*rr as usize + 1) * d]);
                    }
                    UpNode::Sym(..) => unreachable!(),
                }
            }
            let y = net.forward(&x, plain.len());
            scatter(&mut inner, plain, &y);
        }
        if !syms.is_empty() {
            let mut x = Vec::with_capacity(syms.len() * nets.enc_sym.input());
            for &r in syms {
                let UpNode::Sym(c, p) = &nodes[r as usize] else {
                    unreachable!()
                };
                x.extend_from_slice(&inner[*c as usize * d..(*c as usize + 1) * d]);
                x.extend_from_slice(p);
            }
            let y = nets.enc_sym.forward(&x, syms.len());
            scatter(&mut inner, syms, &y);
        }
    }
    inner
}

/// E_VQ of every node of every tree (0 at leaves), as [`Model::vq_errors_forest`].
pub(crate) fn vq_errors(model: &Model, forest: &[TreeRef]) -> Option<Vec<Vec<f64>>> {
    with_nets(model, |nets| {
        let pass = Pass::run(nets, forest, &model.config.normalizer, true);
        forest
            .iter()
            .zip(&pass.node_outer)
            .map(|(tree, rows)| {
                tree.hierarchy
                    .nodes
                    .iter()
                    .zip(rows)
                    .map(|(n, &r)| match n {
                        Node::Leaf { .. } => 0.0,
                        _ if r == u32::MAX => 0.0,
                        _ => pass.snap[r as usize].1 as f64,
                    })
                    .collect()
            })
            .collect()
    })
}

/// Decoded leaf boxes (normalised, per tree in post order of the leaves) and symmetry
/// parameters (per tree in post order of the symmetry nodes), as the adjustment reads them.
pub(crate) struct Heads {
    pub leaves: Vec<Vec<(NodeId, [f32; BOX_SIZE])>>,
    pub syms: Vec<Vec<(NodeId, [f32; SYM_SIZE])>>,
}

/// The box and symmetry heads over the decoded forest (parents snapped when `snap`).
pub(crate) fn heads(model: &Model, forest: &[TreeRef], snap: bool) -> Option<Heads> {
    with_nets(model, |nets| {
        let pass = Pass::run(nets, forest, &model.config.normalizer, snap);
        let d = nets.dim;
        // Distinct (inner, outer) pairs per head.
        let mut leaf_pairs: HashMap<(u32, u32), u32> = HashMap::new();
        let mut sym_pairs: HashMap<(u32, u32), u32> = HashMap::new();
        let (mut leaf_x, mut sym_x) = (Vec::new(), Vec::new());
        // The corrector's inputs: the codes and the input numbers, row for row.
        let (mut leaf_in, mut sym_in): (Vec<f32>, Vec<f32>) = (Vec::new(), Vec::new());
        let mut leaves = Vec::with_capacity(forest.len());
        let mut syms = Vec::with_capacity(forest.len());
        for (t, tree) in forest.iter().enumerate() {
            let (mut lv, mut sv) = (Vec::new(), Vec::new());
            for id in tree.hierarchy.post_order() {
                let key = (pass.node_inner[t][id], pass.node_outer[t][id]);
                let (map, x, inputs, list) = match tree.hierarchy.nodes[id] {
                    Node::Leaf { .. } => (&mut leaf_pairs, &mut leaf_x, &mut leaf_in, &mut lv),
                    Node::Sym { .. } => (&mut sym_pairs, &mut sym_x, &mut sym_in, &mut sv),
                    Node::Adj { .. } => continue,
                };
                let is_leaf = matches!(tree.hierarchy.nodes[id], Node::Leaf { .. });
                let n = map.len() as u32;
                let row = *map.entry(key).or_insert_with(|| {
                    x.extend_from_slice(pass.inner_row(key.0));
                    x.extend_from_slice(pass.outer_row(key.1));
                    if is_leaf {
                        inputs.extend_from_slice(&pass.leaf_params[&key.0]);
                    } else {
                        inputs.extend_from_slice(&pass.sym_params[&key.0]);
                    }
                    n
                });
                list.push((id, row));
            }
            leaves.push(lv);
            syms.push(sv);
        }
        let (lb, sp) = match &nets.fix {
            None => (
                nets.dec_boxes.forward(&leaf_x, leaf_x.len() / (2 * d)),
                nets.dec_sym_params.forward(&sym_x, sym_x.len() / (2 * d)),
            ),
            Some((fix_box, fix_sym)) => (
                correct(fix_box, &leaf_x, &leaf_in, 2 * d, BOX_SIZE),
                correct(fix_sym, &sym_x, &sym_in, 2 * d, SYM_SIZE),
            ),
        };
        let arr =
            |v: &[f32], r: u32, w: usize| -> Vec<f32> { v[r as usize * w..(r as usize + 1) * w].to_vec() };
        Heads {
            leaves: leaves
                .into_iter()
                .map(|l| {
                    l.into_iter()
                        .map(|(id, r)| (id, arr(&lb, r, BOX_SIZE).try_into().expect("12 numbers")))
                        .collect()
                })
                .collect(),
            syms: syms
                .into_iter()
                .map(|s| {
                    s.into_iter()
                        .map(|(id, r)| (id, arr(&sp, r, SYM_SIZE).try_into().expect("8 numbers")))
                        .collect()
                })
                .collect(),
        }
    })
}

/// Input numbers plus the corrector's correction, row for row: rows of `codes` (`width` wide)
/// and of `inputs` (`n` wide) concatenated are the net's input.
fn correct(net: &Mlp, codes: &[f32], inputs: &[f32], width: usize, n: usize) -> Vec<f32> {
    let m = inputs.len() / n;
    let mut x = Vec::with_capacity(m * (width + n));
    for (c, p) in codes.chunks_exact(width).zip(inputs.chunks_exact(n)) {
        x.extend_from_slice(c);
        x.extend_from_slice(p);
    }
    let mut y = net.forward(&x, m);
    for (v, p) in y.iter_mut().zip(inputs) {
        *v += p;
    }
    y
}

/// Synthesis codes [x_in, z_q(x_out)] of one node per tree, as [`Model::synthesis_codes`]
/// (`Err` names a node that is not in its tree).
pub(crate) fn synthesis_codes(
    model: &Model,
    forest: &[TreeRef],
    nodes: &[NodeId],
) -> Option<std::result::Result<Vec<Vec<f32>>, usize>> {
    with_nets(model, |nets| {
        let pass = Pass::run(nets, forest, &model.config.normalizer, true);
        let d = nets.dim;
        let mut rows = Vec::with_capacity(nodes.len());
        for (t, &n) in nodes.iter().enumerate() {
            match (pass.node_inner[t].get(n), pass.node_outer[t].get(n)) {
                (Some(&i), Some(&o)) if i != u32::MAX && o != u32::MAX => rows.push((i, o)),
                _ => return Err(t),
            }
        }
        let mut z = Vec::with_capacity(rows.len() * d);
        for &(_, o) in &rows {
            z.extend_from_slice(pass.outer_row(o));
        }
        let (idx, _) = nets.nearest(&z, rows.len());
        Ok(rows
            .iter()
            .zip(idx)
            .map(|(&(i, _), q)| [pass.inner_row(i), nets.entry(q)].concat())
            .collect())
    })
}

/// Checks shared by the fast pass's tests and the composition's: every output of the fast
/// pass against the tensor pass.
#[cfg(test)]
pub(crate) mod checks {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-5 * (1.0 + a.abs().max(b.abs()))
    }

    /// Every output of the fast pass against the tensor pass over the same forest.
    pub(crate) fn same_as_tensors(model: &Model, forest: &[TreeRef]) {
        assert!(applies(model));
        let fast = model.vq_errors_forest(forest).unwrap();
        let slow = model.vq_errors_forest_tensors(forest).unwrap();
        let mut internal = 0;
        for (t, (f, s)) in fast.iter().zip(&slow).enumerate() {
            assert_eq!(f.len(), s.len());
            for (id, (a, b)) in f.iter().zip(s).enumerate() {
                assert!(close(*a, *b), "tree {t} node {id}: {a} vs {b}");
                internal += (*b > 0.0) as usize;
            }
        }
        assert!(internal > 0, "some node has an error");
        for snap in [true, false] {
            let fast = model.adjust(forest, snap).unwrap();
            let slow = model.adjust_tensors(forest, snap).unwrap();
            for (f, s) in fast.iter().zip(&slow) {
                for (a, b) in f.boxes.iter().zip(&s.boxes) {
                    for (x, y) in a.to_params().iter().zip(b.to_params()) {
                        assert!(close(*x, y), "box {x} vs {y}");
                    }
                }
                assert_eq!(f.symmetries.len(), s.symmetries.len());
                for (a, b) in f.symmetries.iter().zip(&s.symmetries) {
                    assert_eq!(a.0, b.0);
                    for (x, y) in a.1.iter().zip(&b.1) {
                        assert!(close(*x as f64, *y as f64), "symmetry {x} vs {y}");
                    }
                }
            }
        }
        let nodes: Vec<NodeId> = forest.iter().map(|t| t.hierarchy.root).collect();
        let fast = model.synthesis_codes(forest, &nodes).unwrap();
        let slow = model.synthesis_codes_tensors(forest, &nodes).unwrap();
        for (a, b) in fast.iter().zip(&slow) {
            assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().zip(b) {
                assert!(close(*x as f64, *y as f64), "code {x} vs {y}");
            }
        }
        // A node outside its tree is an error on both paths.
        let bad: Vec<NodeId> = forest.iter().map(|t| t.hierarchy.nodes.len()).collect();
        assert!(model.synthesis_codes(forest, &bad).is_err());
    }
}

#[cfg(test)]
mod tests {
    use super::checks::same_as_tensors;
    use super::*;
    use crate::model::synthetic::random_forest;
    use crate::model::tree::refs;
    use crate::model::ModelConfig;
    use crate::model::{fit_normalizer, Tree};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn fast_tanh_is_within_5e7_of_tanh() {
        let xs: Vec<f32> = (-200_000..=200_000)
            .map(|i| i as f32 * 5e-5)
            .chain([-30.0, 30.0, 1e-6, f32::MIN_POSITIVE])
            .collect();
        let mut t = xs.clone();
        tanh_in_place(&mut t);
        let mut worst = 0.0f64;
        for (x, y) in xs.iter().zip(&t) {
            let exact = (*x as f64).tanh();
            worst = worst.max((*y as f64 - exact).abs());
        }
        assert!(worst < 5e-7, "worst error {worst}");
    }

    #[test]
    fn fast_pass_matches_tensors_on_random_forests() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let trees: Vec<Tree> = random_forest(24, 12, &mut rng);
        let cfg = ModelConfig {
            normalizer: fit_normalizer(&trees),
            ..ModelConfig::default()
        };
        let model = Model::new(cfg, 5).unwrap();
        // Entries spread over the codes, so that snapping picks different ones.
        let forest = refs(&trees);
        let plan = model.plan(&forest).unwrap();
        let f = model
            .forward(&plan, super::super::Snap::Off, false, true)
            .unwrap();
        model
            .book
            .init_from(f.internal.as_ref().unwrap(), &mut rng)
            .unwrap();
        same_as_tensors(&model, &forest);
    }
}
