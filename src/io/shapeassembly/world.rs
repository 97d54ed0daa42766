//! Hierarchical execution: each block runs in its own frame and is then mapped onto the cuboid
//! it refines, as the reference's `hier_execute` does (breadth first from `Program_0`;
//! `apply_delta` rotates and moves the block's cuboids onto the refined cuboid and scales their
//! dimensions by the ratio of its size to the declared bbox; copies of a sub-program cuboid made
//! by `reflect` are refined by the mirrored sub-program of `flipRefSubProg`).

use super::checks::{self, Checks, SymCheck};
use super::exec::{Axis, CubeGeom, ExecError, FailKind, FlatStmt, LocalRun};
use super::parse::{Op, Program};
use crate::geom::{Obb, Symmetry, Vec3};
use std::collections::VecDeque;

/// Most blocks one program may execute (sub-programs may be used several times, and copies of
/// refined cuboids are refined again); more would be a corrupt program.
pub const MAX_BLOCKS: usize = 4096;
/// Deepest nesting of sub-programs (the data nests at most 8 deep).
pub const MAX_DEPTH: usize = 64;
/// Most leaf-level cuboids one program may make.
pub const MAX_PARTS: usize = 20_000;

/// A whole program executed into world space.
#[derive(Debug, Clone)]
pub struct Executed {
    /// Executed blocks in the reference's breadth-first order; `blocks[0]` is `Program_0`.
    pub blocks: Vec<ExecBlock>,
    /// World boxes of the leaf-level cuboids, in the reference's scene order.
    pub parts: Vec<Obb>,
    /// The program's own facts, measured on the result.
    pub checks: Checks,
}

/// One block as executed at one place of the shape.
#[derive(Debug, Clone)]
pub struct ExecBlock {
    /// Name of the source block (`Program_K`).
    pub program: String,
    /// Set when this is the mirrored copy of a sub-program.
    pub flipped: Option<Axis>,
    /// The block and item this block refines (None for the root).
    pub parent: Option<(usize, usize)>,
    /// Where the block's bbox lies in world space: the refined cuboid (the root: its own bbox).
    pub placement: CubeGeom,
    /// The bbox the block declares, in its own frame.
    pub declared: CubeGeom,
    /// Its cuboids (the bbox excluded) in creation order.
    pub items: Vec<Item>,
    /// Its `reflect`/`translate` groups, in world space.
    pub groups: Vec<Group>,
}

impl ExecBlock {
    /// Rotation of the block frame into world space.
    pub fn rotation(&self) -> nalgebra::Matrix3<f64> {
        self.placement.rotation()
    }
}

/// A cuboid of a block in world space.
#[derive(Debug, Clone)]
pub struct Item {
    /// The cuboid's name in the program (`cubeN` for copies made by `reflect`/`translate`).
    pub name: String,
    /// Line of the statement that made it.
    pub line: usize,
    /// The cuboid's box in world space.
    pub obb: Obb,
    /// Whether it is a part or is refined by another block.
    pub content: Content,
}

/// What a cuboid of a block is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Content {
    /// A leaf-level cuboid: part index in [`Executed::parts`].
    Leaf(usize),
    /// Refined by the executed block of this index.
    Block(usize),
}

/// Copies made by one `reflect`/`translate`, as item indices of the block; instance k of
/// `symmetry` is meant to map the generator onto `copies[k - 1]`.
#[derive(Debug, Clone)]
pub struct Group {
    /// Line of the `reflect`/`translate` statement (1-based).
    pub line: usize,
    /// Item index of the generator.
    pub generator: usize,
    /// Item indices of the copies, in instance order.
    pub copies: Vec<usize>,
    /// The group in world space.
    pub symmetry: Symmetry,
    /// Largest corner distance between a copy and its instance of the generator.
    pub error: f64,
}

struct Pending {
    block: usize,
    flip: Option<Axis>,
    placement: CubeGeom,
    parent: Option<(usize, usize)>,
    ancestors: Vec<usize>,
}

/// The reference's `apply_delta`: rotate and move a block-frame cuboid onto `abox`, scaling its
/// dimensions by the size ratio of `abox` to the block's bbox `rbox` (positions are not scaled).
pub fn apply_delta(abox: &CubeGeom, rbox: &CubeGeom, cube: &CubeGeom) -> CubeGeom {
    let r = abox.rotation();
    CubeGeom {
        dims: cube.dims.component_mul(&abox.dims.component_div(&rbox.dims)),
        pos: r * cube.pos + (abox.pos - rbox.pos),
        axes: cube.axes.map(|a| r * a),
    }
}

/// The box of a cuboid: a negative dimension is the same box with that axis reversed.
pub fn cube_obb(g: &CubeGeom) -> crate::Result<Obb> {
    let sign = |d: f64| if d < 0.0 { -1.0 } else { 1.0 };
    Obb::new(
        g.pos,
        g.dims.abs(),
        g.axes[0] * sign(g.dims.x),
        g.axes[1] * sign(g.dims.y),
    )
}

/// Largest distance from a corner of either box to the nearest corner of the other: zero
/// exactly when the two are the same set of points, whatever their axis order or signs.
pub fn corner_distance(a: &Obb, b: &Obb) -> f64 {
    let (ca, cb) = (a.corners(), b.corners());
    let directed = |x: &[Vec3; 8], y: &[Vec3; 8]| {
        x.iter()
            .map(|p| y.iter().map(|q| (p - q).norm()).fold(f64::INFINITY, f64::min))
            .fold(0.0, f64::max)
    };
    directed(&ca, &cb).max(directed(&cb, &ca))
}

fn structure(block: &str, line: usize, stmt: String, message: impl Into<String>) -> ExecError {
    ExecError {
        kind: FailKind::Structure,
        block: block.to_string(),
        line,
        stmt,
        message: message.into(),
    }
}

/// Executes a whole program.
pub fn execute(program: &Program) -> Result<Executed, ExecError> {
    let root = &program.blocks[0];
    let dims = match root.stmts.first().map(|s| &s.op) {
        Some(Op::Cuboid { name, dims, .. }) if name == "bbox" => Vec3::from(*dims),
        _ => {
            return Err(structure(
                &root.name,
                root.line,
                String::new(),
                "the root block must start with `bbox = Cuboid(...)`",
            ))
        }
    };
    // Sub-program of each `Cuboid` statement of each block, in statement order (the bbox first),
    // as the reference's `make_hier_prog` lists them.
    let mut decls: Vec<Vec<Option<usize>>> = Vec::with_capacity(program.blocks.len());
    for b in &program.blocks {
        let mut d = Vec::new();
        for s in &b.stmts {
            if let Op::Cuboid { name, .. } = &s.op {
                if name.contains("Program_") {
                    let k = program.block(name).ok_or_else(|| ExecError {
                        kind: FailKind::UnknownBlock,
                        block: b.name.clone(),
                        line: s.line,
                        stmt: s.op.to_string(),
                        message: format!("no block named {name} refines this cuboid"),
                    })?;
                    d.push(Some(k));
                } else {
                    d.push(None);
                }
            }
        }
        decls.push(d);
    }
    let mut expansions: Vec<Option<Vec<FlatStmt>>> = vec![None; program.blocks.len()];
    let mut placement = CubeGeom::unit();
    placement.dims = dims;
    let mut queue = VecDeque::from([Pending {
        block: 0,
        flip: None,
        placement,
        parent: None,
        ancestors: Vec::new(),
    }]);
    let mut blocks: Vec<ExecBlock> = Vec::new();
    let mut parts: Vec<Obb> = Vec::new();
    let mut checks = Checks::default();
    let mut queued = 1;
    while let Some(p) = queue.pop_front() {
        let id = blocks.len();
        let src = &program.blocks[p.block];
        let run = match p.flip {
            None => LocalRun::run(&src.name, &src.stmts)?,
            Some(axis) => {
                if expansions[p.block].is_none() {
                    expansions[p.block] = Some(LocalRun::expand(&src.name, &src.stmts)?);
                }
                let flat: Vec<FlatStmt> = expansions[p.block]
                    .iter()
                    .flatten()
                    .map(|s| FlatStmt {
                        line: s.line,
                        op: s.op.flipped(axis),
                    })
                    .collect();
                LocalRun::run_flat(&src.name, &flat)?
            }
        };
        let rbox = run.cubes[0].geom;
        checks.record_block(&rbox, run.cubes[1..].iter().map(|c| &c.geom));
        checks.attach_gaps.extend(run.attach_gaps());
        let children = &decls[p.block];
        let mut items = Vec::with_capacity(run.cubes.len() - 1);
        for (i, cube) in run.cubes[1..].iter().enumerate() {
            let child = if i + 1 < children.len() {
                children[i + 1].map(|b| (b, None))
            } else if let Some(parent) = cube.parent {
                match children.get(parent) {
                    Some(c) => c.map(|b| (b, cube.parent_axis)),
                    None => {
                        return Err(structure(
                            &src.name,
                            cube.line,
                            String::new(),
                            format!(
                                "{} copies {}, itself a copy: the reference interpreter cannot tell what refines it",
                                cube.name, run.cubes[parent].name
                            ),
                        ))
                    }
                }
            } else {
                None
            };
            let world = apply_delta(&p.placement, &rbox, &cube.geom);
            if world.dims.iter().any(|d| *d < 0.0) {
                checks.negative_dims += 1;
            }
            let obb = cube_obb(&world).map_err(|e| ExecError {
                kind: if world.is_finite() {
                    FailKind::Degenerate
                } else {
                    FailKind::NotFinite
                },
                block: src.name.clone(),
                line: cube.line,
                stmt: String::new(),
                message: format!(
                    "cuboid {}: {}",
                    cube.name,
                    e.to_string().trim_start_matches("box: ")
                ),
            })?;
            let content = match child {
                Some((b, flip)) => {
                    if b == p.block || p.ancestors.contains(&b) {
                        return Err(structure(
                            &src.name,
                            cube.line,
                            String::new(),
                            format!(
                                "{} is refined by {}, which contains it",
                                cube.name, program.blocks[b].name
                            ),
                        ));
                    }
                    if queued >= MAX_BLOCKS || p.ancestors.len() >= MAX_DEPTH {
                        return Err(structure(
                            &src.name,
                            cube.line,
                            String::new(),
                            format!("more than {MAX_BLOCKS} blocks to execute or nested more than {MAX_DEPTH} deep"),
                        ));
                    }
                    let mut ancestors = p.ancestors.clone();
                    ancestors.push(p.block);
                    queue.push_back(Pending {
                        block: b,
                        flip,
                        placement: world,
                        parent: Some((id, i)),
                        ancestors,
                    });
                    queued += 1;
                    Content::Block(queued - 1)
                }
                None => {
                    if parts.len() >= MAX_PARTS {
                        return Err(structure(
                            &src.name,
                            cube.line,
                            String::new(),
                            format!("more than {MAX_PARTS} cuboids"),
                        ));
                    }
                    parts.push(obb);
                    Content::Leaf(parts.len() - 1)
                }
            };
            items.push(Item {
                name: cube.name.clone(),
                line: cube.line,
                obb,
                content,
            });
        }
        let r = p.placement.rotation();
        let offset = p.placement.pos - rbox.pos;
        let groups: Vec<Group> = run
            .groups
            .iter()
            .map(|g| {
                let symmetry = g.symmetry.transformed(&r, &offset);
                let generator = g.generator - 1;
                let copies: Vec<usize> = g.copies.iter().map(|c| c - 1).collect();
                let error = if copies.len() + 1 == symmetry.count() as usize {
                    copies
                        .iter()
                        .enumerate()
                        .map(|(k, &c)| {
                            corner_distance(
                                &symmetry.apply(&items[generator].obb, k as u32 + 1),
                                &items[c].obb,
                            )
                        })
                        .fold(0.0, f64::max)
                } else {
                    f64::INFINITY
                };
                checks.symmetry.push(SymCheck {
                    kind: symmetry.kind_name(),
                    leaf: matches!(items[generator].content, Content::Leaf(_)),
                    error,
                });
                Group {
                    line: g.line,
                    generator,
                    copies,
                    symmetry,
                    error,
                }
            })
            .collect();
        blocks.push(ExecBlock {
            program: src.name.clone(),
            flipped: p.flip,
            parent: p.parent,
            placement: p.placement,
            declared: rbox,
            items,
            groups,
        });
    }
    if parts.is_empty() {
        return Err(structure(
            &root.name,
            root.line,
            String::new(),
            "the program makes no cuboids",
        ));
    }
    checks::record_world(&mut checks, &blocks);
    Ok(Executed {
        blocks,
        parts,
        checks,
    })
}
