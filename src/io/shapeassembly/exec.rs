//! Execution of one block of a ShapeAssembly program in its local frame, following the published
//! interpreter (`code/ShapeAssembly.py` of rkjones4/ShapeAssembly) step by step: the same
//! attachment rules (a first attach translates; later ones scale and rotate an unaligned cuboid,
//! or grow an aligned one towards its target), the same thresholds and the same macro expansion
//! of `squeeze`, `reflect` and `translate` into cuboids and attachments.
//!
//! The block's bounding box `bbox` sits at the origin with identity axes; every cuboid starts
//! there as an axis-aligned box and is moved by its attachments. Numbers are f64 where the
//! reference uses f32, so results agree to float precision except where a threshold is hit
//! within rounding.

use super::parse::{quote, Op, Stmt};
use crate::geom::{Symmetry, Vec3};
use nalgebra::Matrix3;
use std::fmt;

/// Distance thresholds of the reference interpreter.
const EPS: f64 = 0.01;
const SMALL_EPS: f64 = 1e-4;
const COS_DIST_THRESH: f64 = 0.9;
/// Guard added to denominators, as in the reference.
const TINY: f64 = 1e-8;
/// Most copies one `translate` may make; the reference has no limit but more would be a
/// corrupt program rather than a shape.
pub const MAX_TRANSLATE_COPIES: i64 = 1000;

/// A bounding-box axis (`X`, `Y`, `Z` in the language).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// The bbox's x axis (the length direction).
    X,
    /// The bbox's y axis (the height direction; shapes are y-up).
    Y,
    /// The bbox's z axis (the width direction).
    Z,
}

impl Axis {
    /// The axis named `X`, `Y` or `Z` (upper case only); `None` for anything else.
    pub fn parse(s: &str) -> Option<Axis> {
        match s {
            "X" => Some(Axis::X),
            "Y" => Some(Axis::Y),
            "Z" => Some(Axis::Z),
            _ => None,
        }
    }

    /// 0, 1 or 2 for `X`, `Y` or `Z`.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The mirror matrix across the plane normal to this axis.
    pub fn mirror(self) -> Matrix3<f64> {
        let mut d = Vec3::repeat(1.0);
        d[self.index()] = -1.0;
        Matrix3::from_diagonal(&d)
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(["X", "Y", "Z"][self.index()])
    }
}

/// What made a program unexecutable; the short names group skip reasons in import summaries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FailKind {
    /// The file could not be read.
    Unreadable,
    /// The file is not UTF-8 text, or the program does not parse.
    Parse,
    /// A statement names a cuboid its block does not define.
    UnknownCuboid,
    /// A `Program_K` cuboid has no block of that name to refine it.
    UnknownBlock,
    /// `squeeze` names a face other than `right`, `left`, `top`, `bot`, `front`, `back`.
    BadFace,
    /// `reflect` or `translate` names an axis other than `X`, `Y`, `Z`.
    BadAxis,
    /// A statement would move or copy the block's `bbox`.
    MovesBbox,
    /// A cuboid with a zero dimension is used as the frame of an attachment point.
    SingularCuboid,
    /// `translate` asks for more than [`MAX_TRANSLATE_COPIES`] copies.
    TooManyCopies,
    /// A cuboid became NaN or infinite.
    NotFinite,
    /// A placed cuboid is not a valid box (a zero dimension, or coordinates out of range).
    Degenerate,
    /// The blocks do not form a usable program (no root `bbox`, a cuboid refined by a block that
    /// contains it, too many blocks, parts or levels, no cuboids...).
    Structure,
    /// The part hierarchy could not be built from the executed blocks.
    Hierarchy,
}

impl FailKind {
    /// Short lower-case description (`parse error`, `bad axis`...) that groups skip reasons.
    pub fn name(self) -> &'static str {
        match self {
            FailKind::Unreadable => "unreadable file",
            FailKind::Parse => "parse error",
            FailKind::UnknownCuboid => "unknown cuboid",
            FailKind::UnknownBlock => "unknown sub-program",
            FailKind::BadFace => "bad face name",
            FailKind::BadAxis => "bad axis",
            FailKind::MovesBbox => "attach moves the bbox",
            FailKind::SingularCuboid => "zero-size cuboid used as a frame",
            FailKind::TooManyCopies => "too many translate copies",
            FailKind::NotFinite => "NaN or infinite geometry",
            FailKind::Degenerate => "degenerate cuboid",
            FailKind::Structure => "bad program structure",
            FailKind::Hierarchy => "hierarchy construction failed",
        }
    }
}

/// Why a program cannot be executed: the block, the statement (with its line) and the problem.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecError {
    /// What kind of problem it is.
    pub kind: FailKind,
    /// Name of the block being executed (`Program_K`).
    pub block: String,
    /// Line of the statement in the file (1-based; 0 when no single statement is to blame).
    pub line: usize,
    /// The statement as ShapeAssembly text; empty when no single statement is to blame.
    pub stmt: String,
    /// What went wrong.
    pub message: String,
}

impl fmt::Display for ExecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.block)?;
        if !self.stmt.is_empty() {
            write!(f, ": {}", quote(&self.stmt))?;
        }
        write!(f, ": {}", self.message)
    }
}

/// How the attachment that moved a cuboid was satisfied (the reference's four routines).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum AttachClass {
    /// The cuboid's first attachment: a translation.
    First,
    /// An unaligned cuboid's second: scale one dimension, then rotate about the first point.
    Second,
    /// An unaligned cuboid's third or later: orient about the earlier points, maybe scale.
    General,
    /// An aligned cuboid with earlier attachments: grow towards the target if apart.
    Aligned,
}

/// Place, size and orientation of a cuboid (`dims` may turn negative under scaling, as in the
/// reference; the box is then the same set of points with that axis reversed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubeGeom {
    /// Lengths along the local x, y and z axes (the language's length, height and width).
    pub dims: Vec3,
    /// The center.
    pub pos: Vec3,
    /// Right, top and front face normals (local x, y, z).
    pub axes: [Vec3; 3],
}

impl CubeGeom {
    /// The unit cube at the origin with identity axes: a block's bbox before it is placed.
    pub fn unit() -> Self {
        CubeGeom {
            dims: Vec3::repeat(1.0),
            pos: Vec3::zeros(),
            axes: [Vec3::x(), Vec3::y(), Vec3::z()],
        }
    }

    /// Rotation from the cuboid's local axes: the matrix whose columns are `axes`.
    pub fn rotation(&self) -> Matrix3<f64> {
        Matrix3::from_columns(&self.axes)
    }

    /// World point of unit-cube coordinates `p` ([0, 1]^3).
    pub fn point(&self, p: &Vec3) -> Vec3 {
        let mut out = self.pos;
        for k in 0..3 {
            out += self.axes[k] * ((p[k] - 0.5) * self.dims[k]);
        }
        out
    }

    /// Unit-cube coordinates of a world point (None when a dimension is zero: the frame is
    /// singular, where the reference's linear solve fails).
    pub fn rel_pos(&self, g: &Vec3) -> Option<Vec3> {
        if self.dims.iter().any(|&d| d == 0.0) {
            return None;
        }
        let o = self.point(&Vec3::zeros());
        let b = g - o;
        Some(Vec3::from_fn(|k, _| self.axes[k].dot(&b) / self.dims[k]))
    }

    /// The 8 corners in the reference's order.
    pub fn corners(&self) -> [Vec3; 8] {
        let h = self.dims * 0.5;
        std::array::from_fn(|i| {
            let sx = if i & 4 == 0 { 1.0 } else { -1.0 };
            let sy = if i & 2 == 0 { 1.0 } else { -1.0 };
            let sz = if i & 1 == 0 { 1.0 } else { -1.0 };
            self.pos + self.axes[0] * (sx * h.x) + self.axes[1] * (sy * h.y) + self.axes[2] * (sz * h.z)
        })
    }

    /// Whether every dimension, position and axis component is finite.
    pub fn is_finite(&self) -> bool {
        self.dims
            .iter()
            .chain(self.pos.iter())
            .chain(self.axes.iter().flat_map(|a| a.iter()))
            .all(|v| v.is_finite())
    }

    fn rotate(&mut self, r: &Matrix3<f64>) {
        for a in &mut self.axes {
            *a = r * *a;
        }
    }
}

/// Marks a cuboid made by `reflect` or `translate`, so the group survives macro expansion.
#[derive(Debug, Clone, PartialEq)]
pub struct CopyOf {
    /// Name of the cuboid it copies.
    pub generator: String,
    /// The group in the block frame.
    pub symmetry: Symmetry,
    /// Line of the macro.
    pub line: usize,
}

/// A statement of an expanded block: cuboids and attachments only (what the reference's
/// `flipRefSubProg` produces).
#[derive(Debug, Clone, PartialEq)]
pub enum FlatOp {
    /// `name = Cuboid(dims, aligned)`.
    Cuboid {
        /// The cuboid's variable name.
        name: String,
        /// Lengths (l, h, w) along the cuboid's own x, y and z axes.
        dims: Vec3,
        /// Whether it keeps the bbox's axes: later attachments grow it instead of rotating it.
        aligned: bool,
        /// Set when the cuboid is a copy made by `reflect` or `translate`.
        copy_of: Option<CopyOf>,
    },
    /// `attach(a, b, pa, pb)`: point `pa` of `a` meets point `pb` of `b`.
    Attach {
        /// The cuboid that is moved.
        a: String,
        /// The cuboid it is attached to.
        b: String,
        /// The point of `a`, in its unit-cube coordinates (0..=1 per axis).
        pa: Vec3,
        /// The point of `b`, in its unit-cube coordinates (0..=1 per axis).
        pb: Vec3,
    },
}

impl FlatOp {
    /// The same statement in a block mirrored along `axis`: attachment coordinates flip.
    pub fn flipped(&self, axis: Axis) -> FlatOp {
        match self {
            FlatOp::Attach { a, b, pa, pb } => {
                let (mut pa, mut pb) = (*pa, *pb);
                let k = axis.index();
                pa[k] = 1.0 - pa[k];
                pb[k] = 1.0 - pb[k];
                FlatOp::Attach {
                    a: a.clone(),
                    b: b.clone(),
                    pa,
                    pb,
                }
            }
            FlatOp::Cuboid {
                name,
                dims,
                aligned,
                copy_of,
            } => FlatOp::Cuboid {
                name: name.clone(),
                dims: *dims,
                aligned: *aligned,
                // The group is mirrored with the block: a translation along the axis reverses.
                copy_of: copy_of.as_ref().map(|c| CopyOf {
                    symmetry: c.symmetry.transformed(&axis.mirror(), &Vec3::zeros()),
                    ..c.clone()
                }),
            },
        }
    }
}

impl fmt::Display for FlatOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = |v: &Vec3| format!("{:?}, {:?}, {:?}", v.x, v.y, v.z);
        match self {
            FlatOp::Cuboid {
                name, dims, aligned, ..
            } => {
                write!(
                    f,
                    "{name} = Cuboid({}, {})",
                    v(dims),
                    if *aligned { "True" } else { "False" }
                )
            }
            FlatOp::Attach { a, b, pa, pb } => write!(f, "attach({a}, {b}, {}, {})", v(pa), v(pb)),
        }
    }
}

/// A flat statement with the line of the source statement it was expanded from.
#[derive(Debug, Clone, PartialEq)]
pub struct FlatStmt {
    /// Line of the source statement (1-based).
    pub line: usize,
    /// The expanded statement.
    pub op: FlatOp,
}

#[derive(Debug, Clone, Copy)]
struct AttPt {
    cube: usize,
    p: Vec3,
}

/// An attachment obligation recorded on a cuboid: its point, where that point was put, and the
/// other cuboid.
#[derive(Debug, Clone, Copy)]
struct Att {
    ap: AttPt,
    gpos: Vec3,
    other: usize,
}

/// A cuboid during execution.
#[derive(Debug, Clone)]
pub struct Cube {
    /// The cuboid's variable name (`bbox` for the bounding box, `cubeN` for made copies).
    pub name: String,
    /// Line of the statement that made it.
    pub line: usize,
    /// Current place, size and orientation, in the block frame.
    pub geom: CubeGeom,
    /// Whether it keeps the bbox's axes: later attachments grow it instead of rotating it.
    pub aligned: bool,
    /// The cuboid it was copied from by `reflect`/`translate` (index), and the reflect axis.
    pub parent: Option<usize>,
    /// Axis of the `reflect` that made it; `None` for translate copies and originals.
    pub parent_axis: Option<Axis>,
    /// Every attachment touching it (moves and being attached to).
    attachments: Vec<Att>,
    /// Only the attachments that moved it.
    move_atts: Vec<Att>,
}

/// An executed attachment, for checking afterwards whether its points still coincide.
#[derive(Debug, Clone, Copy)]
pub struct AttachLog {
    a: AttPt,
    b: AttPt,
    /// How the attachment was satisfied.
    pub class: AttachClass,
}

/// Copies made by one `reflect`/`translate` (cuboid indices into [`LocalRun::cubes`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LocalGroup {
    /// Line of the `reflect`/`translate` statement (1-based).
    pub line: usize,
    /// Index of the generator in [`LocalRun::cubes`].
    pub generator: usize,
    /// Indices of the copies, in instance order.
    pub copies: Vec<usize>,
    /// The group in the block frame; instance k maps the generator onto `copies[k - 1]`.
    pub symmetry: Symmetry,
}

/// The state of a block after running its statements.
#[derive(Debug, Clone)]
pub struct LocalRun {
    /// `cubes[0]` is the bbox; the rest in creation order.
    pub cubes: Vec<Cube>,
    /// Every executed attachment, in execution order.
    pub attaches: Vec<AttachLog>,
    /// The `reflect`/`translate` groups, in statement order.
    pub groups: Vec<LocalGroup>,
    /// The block as cuboid and attach statements only, in execution order (when recorded).
    pub expanded: Vec<FlatStmt>,
    record: bool,
}

#[derive(Clone, Copy)]
enum Dim {
    Height,
    Width,
    Length,
}

impl Dim {
    /// The reference iterates dimensions in this order.
    const ORDER: [Dim; 3] = [Dim::Height, Dim::Width, Dim::Length];

    fn index(self) -> usize {
        match self {
            Dim::Length => 0,
            Dim::Height => 1,
            Dim::Width => 2,
        }
    }
}

/// The statement being executed (printed only for an error).
#[derive(Clone, Copy)]
enum StmtRef<'a> {
    Src(&'a Op),
    Flat(&'a FlatOp),
}

struct Ctx<'a> {
    block: &'a str,
    line: usize,
    stmt: StmtRef<'a>,
}

impl Ctx<'_> {
    fn err(&self, kind: FailKind, message: impl Into<String>) -> ExecError {
        ExecError {
            kind,
            block: self.block.to_string(),
            line: self.line,
            stmt: match self.stmt {
                StmtRef::Src(op) => op.to_string(),
                StmtRef::Flat(op) => op.to_string(),
            },
            message: message.into(),
        }
    }
}

type Res<T> = std::result::Result<T, ExecError>;

impl LocalRun {
    fn new(record: bool) -> Self {
        LocalRun {
            record,
            cubes: vec![Cube {
                name: "bbox".into(),
                line: 0,
                geom: CubeGeom::unit(),
                aligned: true,
                parent: None,
                parent_axis: None,
                attachments: Vec::new(),
                move_atts: Vec::new(),
            }],
            attaches: Vec::new(),
            groups: Vec::new(),
            expanded: Vec::new(),
        }
    }

    /// Runs a block's source statements.
    pub fn run(block: &str, stmts: &[Stmt]) -> Res<LocalRun> {
        Self::run_source(block, stmts, false)
    }

    /// The block expanded into cuboid and attach statements, as executed (the reference's
    /// `flipRefSubProg` before flipping).
    pub fn expand(block: &str, stmts: &[Stmt]) -> Res<Vec<FlatStmt>> {
        Ok(Self::run_source(block, stmts, true)?.expanded)
    }

    fn run_source(block: &str, stmts: &[Stmt], record: bool) -> Res<LocalRun> {
        let mut run = LocalRun::new(record);
        for s in stmts {
            let ctx = Ctx {
                block,
                line: s.line,
                stmt: StmtRef::Src(&s.op),
            };
            run.op(&ctx, &s.op)?;
        }
        Ok(run)
    }

    /// Runs an expanded (possibly mirrored) block.
    pub fn run_flat(block: &str, stmts: &[FlatStmt]) -> Res<LocalRun> {
        let mut run = LocalRun::new(false);
        for s in stmts {
            let ctx = Ctx {
                block,
                line: s.line,
                stmt: StmtRef::Flat(&s.op),
            };
            match &s.op {
                FlatOp::Cuboid {
                    name,
                    dims,
                    aligned,
                    copy_of,
                } => {
                    let i = run.cuboid(s.line, name, *dims, *aligned, copy_of.clone());
                    if let Some(c) = copy_of {
                        run.regroup(&ctx, i, c)?;
                    }
                }
                FlatOp::Attach { a, b, pa, pb } => run.attach(&ctx, a, b, *pa, *pb)?,
            }
        }
        Ok(run)
    }

    /// Index of a cuboid by name.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.cubes.iter().position(|c| c.name == name)
    }

    fn lookup(&self, ctx: &Ctx, name: &str) -> Res<usize> {
        self.find(name)
            .ok_or_else(|| ctx.err(FailKind::UnknownCuboid, format!("no cuboid named {name}")))
    }

    fn op(&mut self, ctx: &Ctx, op: &Op) -> Res<()> {
        match op {
            Op::Cuboid { name, dims, aligned } => {
                self.cuboid(ctx.line, name, Vec3::from(*dims), *aligned, None);
                Ok(())
            }
            Op::Attach { a, b, pa, pb } => self.attach(ctx, a, b, Vec3::from(*pa), Vec3::from(*pb)),
            Op::Squeeze { a, b, c, face, u, v } => self.squeeze(ctx, a, b, c, face, *u, *v),
            Op::Reflect { a, axis } => self.reflect(ctx, a, axis),
            Op::Translate { a, axis, n, d } => self.translate(ctx, a, axis, *n, *d),
        }
    }

    /// `Cuboid`: a new unit cube at the origin scaled to `dims`, or new dims for an existing name.
    fn cuboid(
        &mut self,
        line: usize,
        name: &str,
        dims: Vec3,
        aligned: bool,
        copy_of: Option<CopyOf>,
    ) -> usize {
        if self.record {
            self.expanded.push(FlatStmt {
                line,
                op: FlatOp::Cuboid {
                    name: name.to_string(),
                    dims,
                    aligned,
                    copy_of,
                },
            });
        }
        if let Some(i) = self.find(name) {
            self.cubes[i].geom.dims = dims;
            return i;
        }
        let mut geom = CubeGeom::unit();
        geom.dims = dims;
        self.cubes.push(Cube {
            name: name.to_string(),
            line,
            geom,
            aligned,
            parent: None,
            parent_axis: None,
            attachments: Vec::new(),
            move_atts: Vec::new(),
        });
        self.cubes.len() - 1
    }

    /// Records a copy declared in an expanded block in its group.
    fn regroup(&mut self, ctx: &Ctx, copy: usize, c: &CopyOf) -> Res<()> {
        let generator = self.lookup(ctx, &c.generator)?;
        match self
            .groups
            .iter_mut()
            .find(|g| g.line == c.line && g.generator == generator)
        {
            Some(g) => g.copies.push(copy),
            None => self.groups.push(LocalGroup {
                line: c.line,
                generator,
                copies: vec![copy],
                symmetry: c.symmetry,
            }),
        }
        Ok(())
    }

    fn pos(&self, ap: &AttPt) -> Vec3 {
        self.cubes[ap.cube].geom.point(&ap.p)
    }

    /// How an attachment point moves when dimension `dim` grows by one.
    fn change_vector(&self, ap: &AttPt, dim: Dim) -> Vec3 {
        let k = dim.index();
        self.cubes[ap.cube].geom.axes[k] * (ap.p[k] - 0.5)
    }

    fn grow(&mut self, cube: usize, dim: Dim, by: f64) {
        self.cubes[cube].geom.dims[dim.index()] += by;
    }

    fn shift(&mut self, cube: usize, by: Vec3) {
        self.cubes[cube].geom.pos += by;
    }

    fn attach(&mut self, ctx: &Ctx, a: &str, b: &str, pa: Vec3, pb: Vec3) -> Res<()> {
        let ia = self.lookup(ctx, a)?;
        let ib = self.lookup(ctx, b)?;
        if ia == 0 {
            return Err(ctx.err(FailKind::MovesBbox, "the bbox cannot be moved"));
        }
        if self.record {
            self.expanded.push(FlatStmt {
                line: ctx.line,
                op: FlatOp::Attach {
                    a: a.to_string(),
                    b: b.to_string(),
                    pa,
                    pb,
                },
            });
        }
        let ap2 = AttPt { cube: ib, p: pb };
        let gpos = self.pos(&ap2);
        self.cubes[ib].attachments.push(Att {
            ap: ap2,
            gpos,
            other: ia,
        });
        let ap1 = AttPt { cube: ia, p: pa };
        let prev: Vec<Att> = self.cubes[ia].attachments.clone();
        let class = if self.cubes[ia].aligned {
            if prev.is_empty() {
                self.first_attach(&ap1, gpos);
                AttachClass::First
            } else {
                self.aligned_attach(ctx, &ap1, &ap2)?;
                AttachClass::Aligned
            }
        } else {
            match prev.len() {
                0 => {
                    self.first_attach(&ap1, gpos);
                    AttachClass::First
                }
                1 => {
                    self.second_attach(&ap1, gpos, &prev[0]);
                    AttachClass::Second
                }
                _ => {
                    self.gen_attach(&ap1, gpos, &prev);
                    AttachClass::General
                }
            }
        };
        let att = Att {
            ap: ap1,
            gpos,
            other: ib,
        };
        self.cubes[ia].attachments.push(att);
        self.cubes[ia].move_atts.push(att);
        self.attaches.push(AttachLog {
            a: ap1,
            b: ap2,
            class,
        });
        if !self.cubes[ia].geom.is_finite() {
            return Err(ctx.err(FailKind::NotFinite, format!("cuboid {a} became NaN or infinite")));
        }
        Ok(())
    }

    fn first_attach(&mut self, ap: &AttPt, gpos: Vec3) {
        let d = gpos - self.pos(ap);
        self.shift(ap.cube, d);
    }

    /// Scales one dimension so the new point is as far from the earlier point as its target,
    /// then rotates about the earlier point onto the target.
    fn second_attach(&mut self, ap: &AttPt, gpos: Vec3, prev: &Att) {
        let (p_ap, p_gpos) = (prev.ap, prev.gpos);
        let a = p_gpos;
        let b = self.pos(ap);
        let c = gpos;
        if (b - c).norm() < SMALL_EPS {
            return;
        }
        let dist = (c - a).norm();
        let solve = |nsf: Vec3, psf: Vec3| {
            let cn = b - a;
            let dn = nsf - psf;
            let at = dn.norm_squared();
            let bt = 2.0 * cn.dot(&dn);
            let ct = cn.norm_squared() - dist * dist;
            let disc = bt * bt - 4.0 * at * ct;
            ((-bt + disc.sqrt()) / (2.0 * at + TINY), disc)
        };
        let mut min_dim = Dim::Height;
        let mut min_sf = 1e8;
        for dim in Dim::ORDER {
            let nsf = self.change_vector(ap, dim);
            let psf = self.change_vector(&p_ap, dim);
            if nsf.abs().sum() + psf.abs().sum() < SMALL_EPS {
                continue;
            }
            let (sf, disc) = solve(nsf, psf);
            if sf.abs() < f64::abs(min_sf) && disc > 0.0 {
                min_sf = sf;
                min_dim = dim;
            }
        }
        if min_sf == 1e8 {
            let all = |p: &AttPt| {
                self.change_vector(p, Dim::Height)
                    + self.change_vector(p, Dim::Length)
                    + self.change_vector(p, Dim::Width)
            };
            let (sf, disc) = solve(all(ap), all(&p_ap));
            if !sf.is_nan() && disc > 0.0 {
                for dim in [Dim::Height, Dim::Length, Dim::Width] {
                    self.grow(ap.cube, dim, sf);
                }
            }
        } else {
            self.grow(ap.cube, min_dim, min_sf);
        }
        let d = p_gpos - self.pos(&p_ap);
        self.shift(ap.cube, d);
        let nb = self.pos(ap) - p_gpos;
        let nc = c - p_gpos;
        if nb.norm() == 0.0 || nc.norm() == 0.0 || (nb - nc).norm() < SMALL_EPS {
            return;
        }
        let r = find_min_rotation(&nb, &nc);
        self.cubes[ap.cube].geom.rotate(&r);
        let d = p_gpos - self.pos(&p_ap);
        self.shift(ap.cube, d);
    }

    fn gen_attach(&mut self, ap: &AttPt, gpos: Vec3, prev: &[Att]) {
        if check_colinear(prev) {
            self.do_orient(ap, gpos, prev);
        }
        self.maybe_scale(ap, gpos, prev);
    }

    /// Rotates about the line through the first two attachment points towards the target.
    fn do_orient(&mut self, ap: &AttPt, gpos: Vec3, prev: &[Att]) {
        let p_ap0 = prev[0].ap;
        let a0 = prev[0].gpos;
        let a1 = prev[1].gpos;
        let b = self.pos(ap);
        let c = gpos;
        let axis = (a0 - a1) / ((a0 - a1).norm() + TINY);
        let den = axis.dot(&axis) + TINY;
        let c_p = c + axis * ((axis.dot(&b) - axis.dot(&c)) / den);
        let a_p = a0 + axis * ((axis.dot(&b) - axis.dot(&a0)) / den);
        let fnv = b - a_p;
        let noc = c_p - a_p;
        let at = fnv.dot(&fnv);
        let bt = 2.0 * (b - a_p).dot(&fnv);
        let ct = (b - a_p).dot(&(b - a_p)) - noc.dot(&noc);
        let sf = (-bt + (bt * bt - 4.0 * at * ct).sqrt()) / (2.0 * at + TINY);
        if sf.is_nan() {
            return;
        }
        let nob = b + fnv * sf - a_p;
        if nob.norm() == 0.0 || noc.norm() == 0.0 || (nob - noc).norm() < EPS {
            return;
        }
        let nb = nob / (nob.norm() + TINY);
        let nc = noc / (noc.norm() + TINY);
        let angle = nb.dot(&nc).acos();
        let mut r = rot_matrix(angle, &axis);
        if (r * nb - nc).norm() > EPS {
            r = rot_matrix(angle, &-axis);
        }
        self.cubes[ap.cube].geom.rotate(&r);
        let d = a0 - self.pos(&p_ap0);
        self.shift(ap.cube, d);
    }

    /// Grows the one dimension (if any) whose change moves the point towards the target.
    fn maybe_scale(&mut self, ap: &AttPt, gpos: Vec3, prev: &[Att]) {
        let b = self.pos(ap);
        let c = gpos;
        let t_dir = c - b;
        if t_dir.norm() < EPS {
            return;
        }
        let nt_dir = t_dir / (t_dir.norm() + TINY);
        let mut best = None;
        for dim in Dim::ORDER {
            let cv = self.change_vector(&prev[0].ap, dim);
            if prev
                .iter()
                .any(|p| (cv - self.change_vector(&p.ap, dim)).norm() > EPS)
            {
                continue;
            }
            let sf = self.change_vector(ap, dim);
            let nsf = sf / (sf.norm() + TINY);
            if nsf.iter().any(|v| v.is_nan()) {
                continue;
            }
            // The reference never raises the threshold (a typo), so the last match wins.
            if nt_dir.dot(&nsf) > COS_DIST_THRESH {
                best = Some(dim);
            }
        }
        let Some(dim) = best else { return };
        let axis = self.change_vector(ap, dim);
        let paxis = self.change_vector(&prev[0].ap, dim);
        let d = 1.0 / ((axis - paxis).norm() + TINY);
        let naxis = axis / (axis.norm() + TINY);
        let t = (naxis.dot(&b) - naxis.dot(&c)) / (naxis.dot(&naxis) + TINY);
        let c_p = c + naxis * t;
        let c_g = c - (c_p - b);
        let sf = (c_g - b).norm();
        self.grow(ap.cube, dim, sf * d);
        let d = prev[0].gpos - self.pos(&prev[0].ap);
        self.shift(ap.cube, d);
    }

    /// An aligned cuboid attached again only grows, towards the closest point of the other
    /// cuboid, when the two are apart.
    fn aligned_attach(&mut self, ctx: &Ctx, ap: &AttPt, oap: &AttPt) -> Res<()> {
        let a = self.cubes[ap.cube].geom;
        let o = self.cubes[oap.cube].geom;
        let singular = || {
            ctx.err(
                FailKind::SingularCuboid,
                format!(
                    "cuboid {} or {} has a zero dimension",
                    self.cubes[ap.cube].name, self.cubes[oap.cube].name
                ),
            )
        };
        let mv = a.dims.max().max(o.dims.max());
        let Some((b, c)) = closest_points(&a, &o, mv * 0.05).map_err(|_| singular())? else {
            return Ok(());
        };
        if (b - c).norm() < mv * 0.05 {
            return Ok(());
        }
        let rp = a.rel_pos(&b).ok_or_else(singular)?.map(|v| v.clamp(0.0, 1.0));
        let n_ap = AttPt { cube: ap.cube, p: rp };
        let o_ap = AttPt {
            cube: ap.cube,
            p: Vec3::repeat(1.0) - rp,
        };
        let ppos = self.pos(&o_ap);
        let delta = |dim: Dim| {
            let k = dim.index();
            let cv = self.change_vector(&n_ap, dim)[k];
            if cv != 0.0 {
                (c[k] - b[k]) / (2.0 * cv)
            } else {
                0.0
            }
        };
        let (dl, dh, dw) = (delta(Dim::Length), delta(Dim::Height), delta(Dim::Width));
        for (dim, d) in [(Dim::Length, dl), (Dim::Height, dh), (Dim::Width, dw)] {
            if d > 0.0 {
                self.grow(ap.cube, dim, d);
            }
        }
        let d = ppos - self.pos(&o_ap);
        self.shift(ap.cube, d);
        Ok(())
    }

    fn bbox_axis(&self, ctx: &Ctx, axis: &str) -> Res<Axis> {
        Axis::parse(axis).ok_or_else(|| ctx.err(FailKind::BadAxis, format!("axis {axis} is not X, Y or Z")))
    }

    fn generator(&self, ctx: &Ctx, a: &str) -> Res<usize> {
        let i = self.lookup(ctx, a)?;
        if i == 0 {
            return Err(ctx.err(FailKind::MovesBbox, "the bbox cannot be copied"));
        }
        Ok(i)
    }

    /// Relative position of `p` in cuboid `n`, clamped to the unit cube.
    fn clamped_rel(&self, ctx: &Ctx, n: usize, p: &Vec3) -> Res<Vec3> {
        let c = &self.cubes[n];
        c.geom
            .rel_pos(p)
            .map(|v| v.map(|x| x.clamp(0.0, 1.0)))
            .ok_or_else(|| {
                ctx.err(
                    FailKind::SingularCuboid,
                    format!("cuboid {} has a zero dimension", c.name),
                )
            })
    }

    /// Makes a copy of cuboid `gen` and re-attaches it through `place` (which maps each of the
    /// generator's own attachments to the copy's point and world target).
    fn make_copy(
        &mut self,
        ctx: &Ctx,
        gen: usize,
        copy_of: CopyOf,
        place: impl Fn(&Self, &Att) -> (Vec3, Vec3),
    ) -> Res<usize> {
        let name = format!("cube{}", self.cubes.len() - 1);
        let (dims, aligned) = (self.cubes[gen].geom.dims, self.cubes[gen].aligned);
        let copy = self.cuboid(ctx.line, &name, dims, aligned, Some(copy_of));
        self.cubes[copy].parent = Some(gen);
        let atts = self.cubes[gen].move_atts.clone();
        for att in &atts {
            let (p, target) = place(self, att);
            let rel = self.clamped_rel(ctx, att.other, &target)?;
            let other = self.cubes[att.other].name.clone();
            self.attach(ctx, &name, &other, p, rel)?;
        }
        Ok(copy)
    }

    fn reflect(&mut self, ctx: &Ctx, a: &str, axis: &str) -> Res<()> {
        let gen = self.generator(ctx, a)?;
        let axis = self.bbox_axis(ctx, axis)?;
        let bbox = self.cubes[0].geom;
        let normal = bbox.axes[axis.index()];
        let symmetry = Symmetry::Reflect {
            normal,
            point: bbox.pos,
        };
        let copy_of = CopyOf {
            generator: a.to_string(),
            symmetry,
            line: ctx.line,
        };
        let copy = self.make_copy(ctx, gen, copy_of, |run, att| {
            let mut p = att.ap.p;
            p[axis.index()] = 1.0 - p[axis.index()];
            (p, reflect_point(&run.pos(&att.ap), &bbox.pos, &normal))
        })?;
        self.cubes[copy].parent_axis = Some(axis);
        self.groups.push(LocalGroup {
            line: ctx.line,
            generator: gen,
            copies: vec![copy],
            symmetry,
        });
        Ok(())
    }

    fn translate(&mut self, ctx: &Ctx, a: &str, axis: &str, n: i64, d: f64) -> Res<()> {
        let gen = self.generator(ctx, a)?;
        let axis = self.bbox_axis(ctx, axis)?;
        if n > MAX_TRANSLATE_COPIES {
            return Err(ctx.err(
                FailKind::TooManyCopies,
                format!("{n} copies (at most {MAX_TRANSLATE_COPIES})"),
            ));
        }
        if n < 1 {
            // The reference's loop `range(1, n + 1)` makes nothing.
            return Ok(());
        }
        let bbox = self.cubes[0].geom;
        let dir = bbox.axes[axis.index()];
        let step = dir * (bbox.dims[axis.index()] * d / n as f64);
        let symmetry = Symmetry::Translate {
            displacement: step,
            count: n as u32 + 1,
        };
        let mut copies = Vec::with_capacity(n as usize);
        for i in 1..=n {
            let copy_of = CopyOf {
                generator: a.to_string(),
                symmetry,
                line: ctx.line,
            };
            let copy = self.make_copy(ctx, gen, copy_of, |run, att| {
                (att.ap.p, run.pos(&att.ap) + step * i as f64)
            })?;
            copies.push(copy);
        }
        self.groups.push(LocalGroup {
            line: ctx.line,
            generator: gen,
            copies,
            symmetry,
        });
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn squeeze(&mut self, ctx: &Ctx, a: &str, b: &str, c: &str, face: &str, u: f64, v: f64) -> Res<()> {
        let bad = || {
            ctx.err(
                FailKind::BadFace,
                format!("face {face} is not one of right, left, top, bot, front, back"),
            )
        };
        let f = Face::parse(face).ok_or_else(bad)?;
        let (at1, ato1) = squeeze_points(f, u, v, b == "bbox");
        let (at2, ato2) = squeeze_points(f.opposite(), u, v, c == "bbox");
        self.attach(ctx, a, b, at1, ato1)?;
        self.attach(ctx, a, c, at2, ato2)
    }

    /// Distance between the two points of every attachment now (in the block frame).
    pub fn attach_gaps(&self) -> impl Iterator<Item = (AttachClass, f64)> + '_ {
        self.attaches
            .iter()
            .map(|l| (l.class, (self.pos(&l.a) - self.pos(&l.b)).norm()))
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Face {
    Right,
    Left,
    Top,
    Bot,
    Front,
    Back,
}

impl Face {
    fn parse(s: &str) -> Option<Face> {
        Some(match s {
            "right" => Face::Right,
            "left" => Face::Left,
            "top" => Face::Top,
            "bot" => Face::Bot,
            "front" => Face::Front,
            "back" => Face::Back,
            _ => return None,
        })
    }

    fn opposite(self) -> Face {
        match self {
            Face::Right => Face::Left,
            Face::Left => Face::Right,
            Face::Top => Face::Bot,
            Face::Bot => Face::Top,
            Face::Front => Face::Back,
            Face::Back => Face::Front,
        }
    }

    /// Center of the face in unit-cube coordinates, the axis it is normal to, and the
    /// coordinate the other cuboid meets it at.
    fn table(self) -> (Vec3, usize, f64) {
        match self {
            Face::Right => (Vec3::new(1.0, 0.5, 0.5), 0, 0.0),
            Face::Left => (Vec3::new(0.0, 0.5, 0.5), 0, 1.0),
            Face::Top => (Vec3::new(0.5, 1.0, 0.5), 1, 0.0),
            Face::Bot => (Vec3::new(0.5, 0.0, 0.5), 1, 1.0),
            Face::Front => (Vec3::new(0.5, 0.5, 1.0), 2, 0.0),
            Face::Back => (Vec3::new(0.5, 0.5, 0.0), 2, 1.0),
        }
    }
}

/// The two points of one half of a squeeze: the face center of the squeezed cuboid and the
/// point (u, v) on the facing side of the other (the same side when it is the bbox).
fn squeeze_points(face: Face, u: f64, v: f64, is_bbox: bool) -> (Vec3, Vec3) {
    let (at1, ind, mut val) = face.table();
    if is_bbox {
        val = 1.0 - val;
    }
    let mut q = [u, v].into_iter();
    let at2 = Vec3::from_fn(|i, _| if i == ind { val } else { q.next().unwrap_or(0.0) });
    (at1, at2)
}

fn reflect_point(p: &Vec3, center: &Vec3, normal: &Vec3) -> Vec3 {
    let d = normal / normal.norm();
    p - d * (2.0 * d.dot(&(p - center)))
}

fn check_colinear(prev: &[Att]) -> bool {
    if prev.len() == 2 {
        return true;
    }
    let o = prev[0].gpos;
    let l = prev[1].gpos - o;
    prev[2..].iter().all(|p| (p.gpos - o).cross(&l).norm() <= EPS)
}

/// Rotation by `angle` about the unit `axis` (Rodrigues), as the reference writes it.
fn rot_matrix(angle: f64, n: &Vec3) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    let (x, y, z) = (n.x, n.y, n.z);
    Matrix3::new(
        c + (1.0 - c) * x * x,
        (1.0 - c) * x * y - s * z,
        (1.0 - c) * x * z + s * y,
        (1.0 - c) * x * y + s * z,
        c + (1.0 - c) * y * y,
        (1.0 - c) * y * z - s * x,
        (1.0 - c) * x * z - s * y,
        (1.0 - c) * y * z + s * x,
        c + (1.0 - c) * z * z,
    )
}

/// The smallest rotation taking direction `cur` to `target`, including the reference's choice of
/// axis for opposite directions.
fn find_min_rotation(cur: &Vec3, target: &Vec3) -> Matrix3<f64> {
    let ncur = cur / cur.norm();
    let ntarget = target / target.norm();
    let normal = ncur.cross(&ntarget);
    if normal.norm() == 0.0 {
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let ry = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0);
        let rz = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let cnormal = if (rx * ncur).dot(&ncur) != 0.0 {
            rx * ncur
        } else if (ry * ncur).dot(&ncur) != 0.0 {
            ry * cur
        } else {
            rz * ncur
        };
        return rot_matrix(std::f64::consts::PI, &(cnormal / cnormal.norm()));
    }
    let angle = ncur.dot(&ntarget).acos();
    if angle == 0.0 || angle.is_nan() {
        return Matrix3::identity();
    }
    rot_matrix(angle, &(normal / normal.norm()))
}

/// Points per axis of the reference's sample grid of a cuboid (10 x 10 x 10 points at unit
/// coordinates (k, j, i) / 9; point `n = i*100 + j*10 + k`).
const GRID: usize = 10;

fn grid_t(i: usize) -> f64 {
    i as f64 / (GRID - 1) as f64
}

/// Squared distances closer than this count as ties, which go to the lower point index (the
/// reference's nearest-neighbour search leaves ties to float noise).
const TIE: f64 = 1e-12;

/// The reference's closest pair of sample points of two cuboids (`getClosestPoints`): `Ok(None)`
/// when a corner of one lies inside the other, or as soon as a pair closer than `near` shows
/// that the closest one is (the caller does nothing then); `Err` when a cuboid has a zero
/// dimension.
///
/// Each point of `a`'s grid is matched to its nearest point of `b`'s grid; the pair with the
/// smallest distance wins. `b`'s grid is a product set in `b`'s frame, so the nearest point is
/// found per axis by rounding, which equals the exhaustive search.
fn closest_points(a: &CubeGeom, b: &CubeGeom, near: f64) -> std::result::Result<Option<(Vec3, Vec3)>, ()> {
    let inside = |g: &CubeGeom, p: &Vec3| -> std::result::Result<bool, ()> {
        let r = g.rel_pos(p).ok_or(())?;
        Ok(r.min() >= 0.0 && r.max() <= 1.0)
    };
    for p in a.corners() {
        if inside(b, &p)? {
            return Ok(None);
        }
    }
    for p in b.corners() {
        if inside(a, &p)? {
            return Ok(None);
        }
    }
    // Work in b's frame: a's grid point (k, j, i) is `base + ux[k] + uy[j] + uz[i]`.
    let rt = b.rotation().transpose();
    let base = rt * (a.pos - b.pos);
    let offsets = |axis: usize| -> [Vec3; GRID] {
        std::array::from_fn(|i| rt * (a.axes[axis] * ((grid_t(i) - 0.5) * a.dims[axis])))
    };
    let (ux, uy, uz) = (offsets(0), offsets(1), offsets(2));
    let coords: [[f64; GRID]; 3] =
        std::array::from_fn(|k| std::array::from_fn(|i| (grid_t(i) - 0.5) * b.dims[k]));
    let scale = b.dims.map(|d| if d == 0.0 { 0.0 } else { (GRID - 1) as f64 / d });
    let last = (GRID - 1) as f64;
    let nearest = |k: usize, l: f64| -> usize {
        // Grid units from the first point; the lower neighbour, then whichever is closer.
        let lo = (l * scale[k] + last / 2.0).clamp(0.0, last) as usize;
        let hi = (lo + 1).min(GRID - 1);
        if (coords[k][hi] - l).abs() < (coords[k][lo] - l).abs() {
            hi
        } else {
            lo
        }
    };
    let mut best = (f64::INFINITY, [0usize; 3], [0usize; 3]);
    for (i, oz) in uz.iter().enumerate() {
        for (j, oy) in uy.iter().enumerate() {
            let row = base + oz + oy;
            for (k, ox) in ux.iter().enumerate() {
                let l = row + ox;
                let idx = [nearest(0, l.x), nearest(1, l.y), nearest(2, l.z)];
                let d: f64 = (0..3).map(|m| (l[m] - coords[m][idx[m]]).powi(2)).sum();
                if d + TIE < best.0 {
                    if d < near * near {
                        return Ok(None);
                    }
                    best = (d, [k, j, i], idx);
                }
            }
        }
    }
    let unit = |g: [usize; 3]| Vec3::new(grid_t(g[0]), grid_t(g[1]), grid_t(g[2]));
    Ok(Some((a.point(&unit(best.1)), b.point(&unit(best.2)))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::shapeassembly::parse::parse_program;
    use std::path::Path;

    fn stmts(body: &str) -> Vec<Stmt> {
        let text = format!("Assembly Program_0 {{\n{body}\n}}\n");
        parse_program(&text, Path::new("t"))
            .unwrap()
            .blocks
            .remove(0)
            .stmts
    }

    fn run(body: &str) -> Res<LocalRun> {
        LocalRun::run("Program_0", &stmts(body))
    }

    fn cube<'a>(r: &'a LocalRun, name: &str) -> &'a CubeGeom {
        &r.cubes[r.find(name).unwrap()].geom
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).norm() < 1e-9
    }

    #[test]
    fn first_attach_translates_points_together() {
        let r = run(
            "bbox = Cuboid(1.0, 2.0, 1.0, True)\ncube0 = Cuboid(0.2, 0.4, 0.2, True)\n\
             attach(cube0, bbox, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5)",
        )
        .unwrap();
        let c = cube(&r, "cube0");
        assert!(close(c.pos, Vec3::new(0.0, -0.8, 0.0)), "{}", c.pos);
        assert!(close(c.dims, Vec3::new(0.2, 0.4, 0.2)));
        let gaps: Vec<_> = r.attach_gaps().collect();
        assert_eq!(gaps.len(), 1);
        assert_eq!(gaps[0].0, AttachClass::First);
        assert!(gaps[0].1 < 1e-12);
    }

    #[test]
    fn squeeze_spans_bbox_and_reflect_mirrors() {
        let r = run(
            "bbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.1, 0.5, 0.1, True)\n\
             squeeze(cube0, bbox, bbox, top, 0.1, 0.2)\nreflect(cube0, X)",
        )
        .unwrap();
        let c = cube(&r, "cube0");
        // Top face on the bbox top at (u, v) = (0.1, 0.2); an aligned cuboid is not stretched.
        assert!(close(c.pos, Vec3::new(-0.4, 0.25, -0.3)), "{}", c.pos);
        let m = cube(&r, "cube1");
        assert!(close(m.pos, Vec3::new(0.4, 0.25, -0.3)), "{}", m.pos);
        assert_eq!(r.groups.len(), 1);
        assert_eq!(r.groups[0].copies, vec![2]);
        assert_eq!(r.cubes[2].parent, Some(1));
        assert_eq!(r.cubes[2].parent_axis, Some(Axis::X));
        // Expansion: 2 cuboids + bbox, 2 squeeze attaches and 2 copy attaches.
        let text = "Assembly P {\nbbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.1, 0.5, 0.1, True)\n\
             squeeze(cube0, bbox, bbox, top, 0.1, 0.2)\nreflect(cube0, X)\n}";
        let prog = parse_program(text, Path::new("t")).unwrap();
        assert_eq!(LocalRun::expand("P", &prog.blocks[0].stmts).unwrap().len(), 7);
    }

    #[test]
    fn unaligned_second_attach_stretches_and_rotates() {
        // A bar from the bbox bottom centre to a point at the top: it keeps its first point,
        // grows to the distance and turns onto the second.
        let r = run(
            "bbox = Cuboid(2.0, 2.0, 2.0, True)\ncube0 = Cuboid(0.1, 1.0, 0.1, False)\n\
             attach(cube0, bbox, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5)\n\
             attach(cube0, bbox, 0.5, 1.0, 0.5, 1.0, 1.0, 0.5)",
        )
        .unwrap();
        let c = cube(&r, "cube0");
        let bottom = c.point(&Vec3::new(0.5, 0.0, 0.5));
        let top = c.point(&Vec3::new(0.5, 1.0, 0.5));
        assert!(close(bottom, Vec3::new(0.0, -1.0, 0.0)), "{bottom}");
        assert!((top - Vec3::new(1.0, 1.0, 0.0)).norm() < 1e-6, "{top}");
        assert!((c.dims.y - 5f64.sqrt()).abs() < 1e-6, "{}", c.dims);
        // Still a rotation.
        assert!((c.axes[0].cross(&c.axes[1]) - c.axes[2]).norm() < 1e-12);
        let classes: Vec<_> = r.attach_gaps().map(|g| g.0).collect();
        assert_eq!(classes, vec![AttachClass::First, AttachClass::Second]);
        assert!(r.attach_gaps().all(|g| g.1 < 1e-6));
    }

    #[test]
    fn translate_spaces_copies_over_the_bbox() {
        let r = run(
            "bbox = Cuboid(1.0, 1.0, 2.0, True)\ncube0 = Cuboid(0.1, 0.1, 0.1, True)\n\
             attach(cube0, bbox, 0.5, 0.5, 0.0, 0.5, 0.5, 0.0)\ntranslate(cube0, Z, 3, 0.9)",
        )
        .unwrap();
        let z: Vec<f64> = (1..5).map(|i| r.cubes[i].geom.pos.z).collect();
        for (k, z) in z.iter().enumerate() {
            assert!((z - (-1.0 + 0.05 + 0.6 * k as f64)).abs() < 1e-9, "{k} {z}");
        }
        let g = &r.groups[0];
        assert_eq!(g.copies, vec![2, 3, 4]);
        match g.symmetry {
            Symmetry::Translate { displacement, count } => {
                assert_eq!(count, 4);
                assert!(close(displacement, Vec3::new(0.0, 0.0, 0.6)));
            }
            _ => panic!(),
        }
    }

    #[test]
    fn aligned_cuboid_grows_to_reach_a_detached_target() {
        // cube1 sits above cube0 with a gap; attaching it again to cube0 makes it grow down.
        let r = run(
            "bbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.4, 0.2, 0.4, True)\n\
             cube1 = Cuboid(0.4, 0.2, 0.4, True)\n\
             attach(cube0, bbox, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5)\n\
             attach(cube1, bbox, 0.5, 1.0, 0.5, 0.5, 1.0, 0.5)\n\
             attach(cube1, cube0, 0.5, 0.0, 0.5, 0.5, 1.0, 0.5)",
        )
        .unwrap();
        let c = cube(&r, "cube1");
        // Top stays on the bbox top; the bottom comes down to the top of cube0 (y = -0.3),
        // sampled on the 10-point grids.
        assert!((c.pos.y + c.dims.y / 2.0 - 0.5).abs() < 1e-9);
        assert!((c.pos.y - c.dims.y / 2.0 + 0.3).abs() < 1e-9, "{c:?}");
        assert_eq!(r.attach_gaps().last().unwrap().0, AttachClass::Aligned);
    }

    #[test]
    fn flipped_expansion_mirrors_the_block() {
        let body = "bbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.2, 0.2, 0.2, True)\n\
             attach(cube0, bbox, 0.0, 0.5, 0.5, 0.0, 0.5, 0.5)\nreflect(cube0, Z)";
        let r = run(body).unwrap();
        let flat: Vec<FlatStmt> = LocalRun::expand("Program_0", &stmts(body))
            .unwrap()
            .iter()
            .map(|s| FlatStmt {
                line: s.line,
                op: s.op.flipped(Axis::X),
            })
            .collect();
        let f = LocalRun::run_flat("Program_0", &flat).unwrap();
        let o = cube(&r, "cube0").pos;
        assert!(close(cube(&f, "cube0").pos, Vec3::new(-o.x, o.y, o.z)));
        assert!(close(cube(&f, "cube1").pos, Vec3::new(-o.x, o.y, -o.z)));
        assert_eq!(f.groups.len(), 1);
        assert_eq!(f.groups[0].copies, vec![2]);
        assert_eq!(f.cubes[2].parent, None);
    }

    #[test]
    fn unexecutable_statements_are_named() {
        for (body, kind) in [
            ("bbox = Cuboid(1.0, 1.0, 1.0, True)\nattach(cube9, bbox, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5)", FailKind::UnknownCuboid),
            ("bbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.1, 0.1, 0.1, True)\nsqueeze(cube0, bbox, bbox, up, 0.5, 0.5)", FailKind::BadFace),
            ("bbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.1, 0.1, 0.1, True)\nreflect(cube0, W)", FailKind::BadAxis),
            ("bbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.1, 0.1, 0.1, True)\nattach(bbox, cube0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5)", FailKind::MovesBbox),
            ("bbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.1, 0.1, 0.1, True)\ntranslate(cube0, X, 5000, 0.5)", FailKind::TooManyCopies),
            ("bbox = Cuboid(1.0, 1.0, 1.0, True)\ncube0 = Cuboid(0.0, 0.1, 0.1, True)\ncube1 = Cuboid(0.1, 0.1, 0.1, True)\n\
              attach(cube1, cube0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5)\nreflect(cube1, X)", FailKind::SingularCuboid),
        ] {
            let e = run(body).unwrap_err();
            assert_eq!(e.kind, kind, "{e}");
            assert!(e.to_string().contains("Program_0"), "{e}");
        }
    }

    #[test]
    fn closest_points_match_exhaustive_search() {
        let grid = |g: &CubeGeom| -> Vec<Vec3> {
            (0..1000)
                .map(|n| g.point(&Vec3::new(grid_t(n % 10), grid_t(n / 10 % 10), grid_t(n / 100))))
                .collect()
        };
        let mut a = CubeGeom::unit();
        a.dims = Vec3::new(0.3, 0.2, 0.5);
        a.pos = Vec3::new(-0.6, 0.1, 0.0);
        let mut b = CubeGeom::unit();
        b.dims = Vec3::new(0.3, -0.7, 1.1);
        b.pos = Vec3::new(0.4, 0.2, -0.3);
        b.rotate(&rot_matrix(0.7, &Vec3::new(1.0, 2.0, 2.0).normalize()));
        for (a, b) in [(a, b), (b, a)] {
            let (pa, pb) = closest_points(&a, &b, 0.0).unwrap().unwrap();
            let (ga, gb) = (grid(&a), grid(&b));
            let mut best = (f64::INFINITY, 0, 0);
            for (i, p) in ga.iter().enumerate() {
                for (j, q) in gb.iter().enumerate() {
                    let d = (p - q).norm_squared();
                    if d + TIE < best.0 {
                        best = (d, i, j);
                    }
                }
            }
            assert!((pa - ga[best.1]).norm() < 1e-12 && (pb - gb[best.2]).norm() < 1e-12);
        }
        // Overlapping cuboids: no pair.
        assert_eq!(closest_points(&a, &a, 0.0), Ok(None));
        assert_eq!(closest_points(&a, &b, 10.0), Ok(None));
    }
}
