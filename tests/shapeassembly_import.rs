//! ShapeAssembly import: known answers on small programs, the programs' own facts on a sample of
//! the real data, the import's index/notes/skips, and fuzzed inputs that must not panic.

use proptest::prelude::*;
use scores::geom::{Obb, Symmetry, Vec3};
use scores::io::shapeassembly::exec::AttachClass;
use scores::io::shapeassembly::world::{corner_distance, Content};
use scores::io::shapeassembly::{
    self as sa, build_shape, convert_text, execute, parse_program, CheckSummary,
};
use scores::io::{DatasetIndex, ImportOptions, Split};
use scores::structure::builder::BuildOptions;
use scores::structure::{Node, Shape};
use std::path::{Path, PathBuf};

/// Legs (two squeezed, two reflected), a seat, and a reflected sub-program (a post, a top bar
/// and a board translated three times).
const CHAIR: &str = "Assembly Program_0 {
	bbox = Cuboid(1.0, 1.0, 1.0, True)
	Program_1 = Cuboid(1.0, 0.5, 1.0, True)
	cube1 = Cuboid(1.0, 0.1, 1.0, True)
	Program_2 = Cuboid(0.2, 0.4, 0.2, True)
	attach(Program_1, bbox, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5)
	attach(cube1, Program_1, 0.5, 0.0, 0.5, 0.5, 1.0, 0.5)
	attach(Program_2, cube1, 0.5, 0.0, 0.5, 0.2, 1.0, 0.5)
	reflect(Program_2, X)
}
Assembly Program_1 {
	bbox = Cuboid(1.0, 0.5, 1.0, True)
	cube0 = Cuboid(0.1, 0.5, 0.1, True)
	cube1 = Cuboid(0.1, 0.5, 0.1, True)
	squeeze(cube0, bbox, bbox, top, 0.05, 0.05)
	squeeze(cube1, bbox, bbox, top, 0.05, 0.95)
	reflect(cube0, X)
	reflect(cube1, X)
}
Assembly Program_2 {
	bbox = Cuboid(0.2, 0.4, 0.2, True)
	cube0 = Cuboid(0.05, 0.4, 0.05, True)
	cube1 = Cuboid(0.2, 0.05, 0.05, True)
	cube2 = Cuboid(0.02, 0.1, 0.02, True)
	squeeze(cube0, bbox, bbox, top, 0.125, 0.5)
	attach(cube1, bbox, 0.5, 1.0, 0.5, 0.5, 1.0, 0.5)
	attach(cube2, bbox, 0.5, 0.0, 0.5, 0.5, 0.0, 0.1)
	translate(cube2, Z, 3, 0.8)
}
";

fn convert(text: &str) -> (sa::Executed, Shape) {
    let prog = parse_program(text, Path::new("mem.txt")).unwrap();
    let exec = execute(&prog).unwrap();
    let (shape, _) = build_shape(&exec, "t-0", Some("t"), &BuildOptions::default()).unwrap();
    (exec, shape)
}

fn has_box(shape: &Shape, center: Vec3, lengths: Vec3) -> bool {
    let want = Obb::axis_aligned(center, lengths);
    shape.parts.iter().any(|p| corner_distance(&p.obb, &want) < 1e-9)
}

/// Every symmetry node's instance k reproduces its copies: the stored parts exactly (to
/// 1e-12) and the executed cuboids to 1e-6. Returns how many copies were checked.
fn check_symmetry_copies(exec: &sa::Executed, shape: &Shape) -> usize {
    let h = shape.hierarchy.as_ref().unwrap();
    let mut n = 0;
    for id in h.post_order() {
        if let Node::Sym {
            child,
            symmetry,
            copies,
        } = &h.nodes[id]
        {
            let gen = h.all_parts(*child);
            assert_eq!(
                copies.len(),
                (symmetry.count() as usize - 1) * gen.len(),
                "{}",
                shape.id
            );
            for (k, g, c) in h.sym_instances(id) {
                let inst = symmetry.apply(&shape.parts[g].obb, k);
                assert!(inst.max_param_diff(&shape.parts[c].obb) < 1e-12, "{}", shape.id);
                let raw = corner_distance(&inst, &exec.parts[c]);
                assert!(raw < 1e-6, "{}: copy {c} is {raw} from its instance", shape.id);
                n += 1;
            }
        }
    }
    n
}

#[test]
fn small_chair_has_known_parts_and_hierarchy() {
    let (exec, shape) = convert(CHAIR);
    shape.validate().unwrap();
    // 4 legs + seat + 2 x (post, bar, 4 boards); the bboxes and the refined cuboids are not parts.
    assert_eq!(shape.parts.len(), 17);
    assert_eq!(exec.parts.len(), 17);
    assert_eq!(shape.category.as_deref(), Some("t"));
    for (k, p) in shape.parts.iter().enumerate() {
        let prov = p.provenance.as_ref().unwrap();
        assert_eq!((prov.shape.as_str(), prov.part), ("t-0", k));
    }
    // Legs: squeezed between the bottom and top of the leg block (y in [-0.5, 0]).
    let leg = Vec3::new(0.1, 0.5, 0.1);
    for (x, z) in [(-0.45, -0.45), (0.45, -0.45), (-0.45, 0.45), (0.45, 0.45)] {
        assert!(has_box(&shape, Vec3::new(x, -0.25, z), leg), "leg at {x} {z}");
    }
    assert!(has_box(
        &shape,
        Vec3::new(0.0, 0.05, 0.0),
        Vec3::new(1.0, 0.1, 1.0)
    ));
    // The sub-program sits on the seat at x = -0.3; its post is at the left of its block.
    assert!(has_box(
        &shape,
        Vec3::new(-0.3 - 0.1 + 0.025, 0.3, 0.0),
        Vec3::new(0.05, 0.4, 0.05)
    ));
    // Its reflected copy runs the mirrored sub-program: the post is at the right.
    assert!(has_box(
        &shape,
        Vec3::new(0.3 + 0.1 - 0.025, 0.3, 0.0),
        Vec3::new(0.05, 0.4, 0.05)
    ));
    // Boards: z from -0.1 + 0.01 in steps of 0.2 * 0.8 / 3.
    for side in [-0.3, 0.3] {
        for k in 0..4 {
            let z = -0.08 + k as f64 * 0.16 / 3.0;
            assert!(
                has_box(&shape, Vec3::new(side, 0.15, z), Vec3::new(0.02, 0.1, 0.02)),
                "{side} {k}"
            );
        }
    }
    // Every leaf-level part of the generator block has its mirror image in the copy's block.
    let mirror = Symmetry::Reflect {
        normal: Vec3::x(),
        point: Vec3::zeros(),
    };
    let (gen_block, copy_block) = (&exec.blocks[2], &exec.blocks[3]);
    assert_eq!((gen_block.flipped, copy_block.flipped.is_some()), (None, true));
    for item in &gen_block.items {
        let m = mirror.apply(&item.obb, 1);
        assert!(
            copy_block
                .items
                .iter()
                .any(|o| corner_distance(&o.obb, &m) < 1e-9),
            "{}",
            item.name
        );
    }
    // Hierarchy: 2 leg reflections, the translation of the sub-program block and the
    // reflection of the sub-program (its 6 parts mirrored) are symmetry nodes.
    let h = shape.hierarchy.as_ref().unwrap();
    let syms: Vec<&str> = h
        .nodes
        .iter()
        .filter_map(|n| match n {
            Node::Sym { symmetry, .. } => Some(symmetry.kind_name()),
            _ => None,
        })
        .collect();
    assert_eq!(syms.iter().filter(|k| **k == "reflect").count(), 3);
    assert_eq!(syms.iter().filter(|k| **k == "translate").count(), 1);
    assert_eq!(check_symmetry_copies(&exec, &shape), 2 + 3 + 6);
    let (leaves, adj, sym) = h.type_counts();
    assert_eq!((leaves, sym), (17 - 11, 4));
    let sub = h
        .nodes
        .iter()
        .find_map(|n| match n {
            Node::Sym { child, copies, .. } if copies.len() == 6 => Some(*child),
            _ => None,
        })
        .expect("the reflected sub-program is one symmetry node");
    assert_eq!(h.all_parts(sub).len(), 6);
    assert_eq!(adj, leaves - 1);
    // The translation in the mirrored block still steps along +z.
    for n in &h.nodes {
        if let Node::Sym {
            symmetry: Symmetry::Translate { displacement, count },
            ..
        } = n
        {
            assert_eq!(*count, 4);
            assert!((displacement - Vec3::new(0.0, 0.0, 0.16 / 3.0)).norm() < 1e-12);
        }
    }
    // The checks see a clean program.
    let c = &exec.checks;
    assert!(
        c.bbox_excess.iter().all(|(e, _)| *e < 1e-12),
        "{:?}",
        c.bbox_excess
    );
    assert!(c.symmetry.iter().all(|s| s.error < 1e-9));
    assert_eq!(c.attach_violations(AttachClass::First), 0);
}

#[test]
fn unexecutable_programs_say_why() {
    for (from, to, needle) in [
        (
            "squeeze(cube0, bbox, bbox, top",
            "squeeze(cube0, bbox, bbox, up",
            "face up",
        ),
        ("reflect(cube0, X)", "reflect(cube9, X)", "no cuboid named cube9"),
        (
            "Program_2 = Cuboid(0.2",
            "Program_7 = Cuboid(0.2",
            "no block named Program_7",
        ),
        (
            "cube0 = Cuboid(0.05, 0.4",
            "cube0 = Cuboid(0.0, 0.4",
            "degenerate",
        ),
    ] {
        let text = CHAIR.replacen(from, to, 1);
        let e = convert_text(&text, Path::new("prog.txt"), "x", None, &BuildOptions::default()).unwrap_err();
        assert!(e.message.starts_with("prog.txt: line "), "{}", e.message);
        assert!(e.message.contains(needle), "{}", e.message);
    }
    for (text, needle) in [
        // A sub-program that refines one of its own cuboids would never end.
        (
            CHAIR
                .replace(
                    "cube2 = Cuboid(0.02, 0.1, 0.02, True)",
                    "Program_2 = Cuboid(0.02, 0.1, 0.02, True)",
                )
                .replace("(cube2", "(Program_2"),
            "refined by Program_2, which contains it",
        ),
        (
            "Assembly Program_0 {\n\tbbox = Cuboid(1.0, 1.0, 1.0, True)\n}\n".into(),
            "makes no cuboids",
        ),
        (
            "Assembly Program_0 {\n\tcube0 = Cuboid(1.0, 1.0, 1.0, True)\n}\n".into(),
            "must start with `bbox",
        ),
        // A copy of a copy of a refined cuboid: the reference cannot tell what refines it.
        (
            CHAIR.replace(
                "reflect(Program_2, X)",
                "reflect(Program_2, X)\n\treflect(cube3, Z)",
            ),
            "itself a copy",
        ),
    ] {
        let e = convert_text(&text, Path::new("p.txt"), "x", None, &BuildOptions::default()).unwrap_err();
        assert!(e.message.contains(needle), "{}", e.message);
    }
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// A small data folder: two chairs and a table that work, a parse error and an unknown cuboid.
fn data_folder(dir: &Path) {
    write(&dir.join("chair/10.txt"), CHAIR);
    write(
        &dir.join("chair/11.txt"),
        &CHAIR.replace("0.125, 0.5)", "0.25, 0.5)"),
    );
    write(
        &dir.join("chair/12.txt"),
        &CHAIR.replace("0.05, 0.95)", "0.05, 0.9.5)"),
    );
    write(
        &dir.join("chair/13.txt"),
        &CHAIR.replace("reflect(cube1, X)", "reflect(cube5, X)"),
    );
    write(&dir.join("table/7.txt"), CHAIR);
    write(&dir.join("splits/chair/train.txt"), "10\n13\n");
    write(&dir.join("splits/chair/val.txt"), "11\n99\n");
}

fn all_files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn import_writes_index_splits_skips_and_notes() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("sa");
    data_folder(&data);
    let out = tmp.path().join("ds");
    let report = sa::import(&data, &out, &ImportOptions::default()).unwrap();
    let idx = DatasetIndex::load(&out).unwrap();
    assert_eq!(idx, report.index);
    assert_eq!(idx.kind, "shapeassembly");
    let ids: Vec<(&str, Split)> = idx.shapes.iter().map(|e| (e.id.as_str(), e.split)).collect();
    assert_eq!(ids[..2], [("chair-10", Split::Train), ("chair-11", Split::Test)]);
    assert_eq!(ids[2].0, "table-7");
    assert!(idx.shapes.iter().all(|e| e.parts == 17));
    assert_eq!(idx.skipped.len(), 2);
    assert_eq!(idx.skipped[0].source, "chair/12.txt");
    assert!(
        idx.skipped[0].reason.contains("12.txt: line 16:"),
        "{}",
        idx.skipped[0].reason
    );
    assert!(idx.skipped[0].reason.contains("`0.9.5` is not a number"));
    assert!(idx.skipped[0].reason.contains("squeeze(cube1"));
    assert_eq!(idx.skipped[1].source, "chair/13.txt");
    assert!(idx.skipped[1]
        .reason
        .contains("line 18: Program_1: `reflect(cube5, X)`: no cuboid named cube5"));
    let notes = report.notes.join("\n");
    assert!(
        notes.contains("chair: 2 imported (1 train, 1 test), 2 skipped"),
        "{notes}"
    );
    assert!(
        notes.contains("skip reasons: parse error 1, unknown cuboid 1"),
        "{notes}"
    );
    assert!(
        notes.contains("1 ids of the split lists have no program file"),
        "{notes}"
    );
    assert!(notes.contains("table: 1 imported"), "{notes}");
    assert!(notes.contains("1 programs are in neither split list"), "{notes}");
    assert!(
        notes.contains("symmetry nodes: 9 reflect, 3 translate"),
        "{notes}"
    );
    let shape = scores::io::load_shape(out.join(&idx.shapes[0].file)).unwrap();
    assert_eq!(shape.id, "chair-10");
    assert_eq!(shape.category.as_deref(), Some("chair"));
    assert_eq!(shape, convert(CHAIR).1.with_id("chair-10", "chair"));

    // Output is deterministic, and an existing dataset is only replaced when asked.
    let first = all_files(&out);
    assert!(sa::import(&data, &out, &ImportOptions::default()).is_err());
    let force = ImportOptions {
        overwrite: true,
        ..Default::default()
    };
    sa::import(&data, &out, &force).unwrap();
    assert_eq!(all_files(&out), first);

    // One category only; an unknown one is an error naming the ones there are.
    let only = ImportOptions {
        category: Some("table".into()),
        ..Default::default()
    };
    let r = sa::import(&data, &tmp.path().join("t"), &only).unwrap();
    assert_eq!(r.index.shapes.len(), 1);
    let bad = ImportOptions {
        category: Some("lamp".into()),
        ..Default::default()
    };
    let e = sa::import(&data, &tmp.path().join("l"), &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no category \"lamp\" (it has chair, table)"), "{e}");
    assert!(sa::import(&data.join("chair/10.txt"), &tmp.path().join("f"), &only).is_err());
}

trait WithId {
    fn with_id(self, id: &str, category: &str) -> Shape;
}

impl WithId for Shape {
    fn with_id(mut self, id: &str, category: &str) -> Shape {
        self.id = id.into();
        self.category = Some(category.into());
        for p in &mut self.parts {
            p.provenance.as_mut().unwrap().shape = id.into();
        }
        self
    }
}

fn data_dir() -> Option<PathBuf> {
    scores::shared_data_for_test("shapeassembly")
}

/// Every `step`-th program of each category.
fn sample(dir: &Path, step: usize) -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    for cat in ["chair", "table", "storage"] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join(cat))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        out.extend(files.into_iter().step_by(step).map(|f| (cat.to_string(), f)));
    }
    out
}

/// The programs' own facts, checked on converted real programs.
fn check_real(files: &[(String, PathBuf)]) -> CheckSummary {
    let mut summary = CheckSummary::default();
    let (mut blocks, mut first, mut second, mut leaf_groups, mut sym_nodes, mut copies) = (0, 0, 0, 0, 0, 0);
    let (mut bad_first, mut bad_second, mut bad_box) = (0, 0, 0);
    let mut unmatched_sub = 0;
    for (cat, f) in files {
        let text = std::fs::read_to_string(f).unwrap();
        let prog = parse_program(&text, f).unwrap();
        let exec = match execute(&prog) {
            Ok(e) => e,
            // The one program of the data whose execution squashes a cuboid flat.
            Err(e) if f.ends_with("table/21100.txt") => {
                assert!(e.to_string().contains("degenerate"), "{e}");
                continue;
            }
            Err(e) => panic!("{}: {e}", f.display()),
        };
        let id = format!("{cat}-{}", f.file_stem().unwrap().to_string_lossy());
        let (shape, stats) = build_shape(&exec, &id, Some(cat), &BuildOptions::default()).unwrap();
        shape.validate().unwrap();
        // Leaves are exactly the leaf-level cuboids: one part per executed leaf, in order.
        assert_eq!(shape.parts.len(), exec.parts.len());
        let leaves: usize = exec
            .blocks
            .iter()
            .flat_map(|b| &b.items)
            .filter(|i| matches!(i.content, Content::Leaf(_)))
            .count();
        assert_eq!(leaves, shape.parts.len());
        copies += check_symmetry_copies(&exec, &shape);
        sym_nodes += stats.reflect_nodes + stats.translate_nodes;
        let c = &exec.checks;
        blocks += c.bbox_excess.len();
        bad_box += c
            .bbox_excess
            .iter()
            .filter(|(e, _)| *e > sa::checks::BBOX_TOL)
            .count();
        first += c.attach_gaps.iter().filter(|g| g.0 == AttachClass::First).count();
        second += c
            .attach_gaps
            .iter()
            .filter(|g| g.0 == AttachClass::Second)
            .count();
        bad_first += c.attach_violations(AttachClass::First);
        bad_second += c.attach_violations(AttachClass::Second);
        leaf_groups += c.symmetry.iter().filter(|s| s.leaf).count();
        // Every reflect/translate group over a leaf whose copies match is a symmetry node, or
        // lies inside the copy of a symmetric sub-program (its parts are that node's copies).
        let h = shape.hierarchy.as_ref().unwrap();
        let (mut generators, mut copied) = (Vec::new(), Vec::new());
        for n in &h.nodes {
            if let Node::Sym { child, copies, .. } = n {
                generators.push(*child);
                copied.extend(copies.iter().copied());
            }
        }
        for b in &exec.blocks {
            for g in b.groups.iter().filter(|g| g.error <= sa::checks::SYMMETRY_TOL) {
                let Content::Leaf(p) = b.items[g.generator].content else {
                    continue;
                };
                let is_sym = generators
                    .iter()
                    .any(|&c| matches!(h.nodes[c], Node::Leaf { part } if part == p));
                assert!(
                    is_sym || copied.contains(&p),
                    "{id}: group at line {} lost",
                    g.line
                );
            }
        }
        assert_eq!(
            h.nodes.iter().filter(|n| matches!(n, Node::Sym { .. })).count(),
            stats.reflect_nodes + stats.translate_nodes
        );
        unmatched_sub += stats.subprogram_groups;
        summary.add(c);
    }
    for line in summary.lines() {
        eprintln!("{line}");
    }
    // Measured on the whole data: 9.5% of blocks poke out of their bbox by more than 2e-3
    // (4% by more than 0.01); a first attachment is undone later in 82 of 133196 cases, a
    // second in 10 of 11818; 99.3% of leaf groups copy their generator exactly.
    assert!(
        bad_box * 100 < blocks * 15,
        "{bad_box} of {blocks} blocks leave their bbox"
    );
    assert!(
        bad_first * 500 < first.max(1),
        "{bad_first} of {first} first attachments apart"
    );
    assert!(
        bad_second * 100 < second.max(1),
        "{bad_second} of {second} second attachments apart"
    );
    // Symmetric sub-programs are symmetry nodes too (the whole data: 44 of about 4070 are
    // not, because their copies' parts are not the generator's instances).
    assert!(
        sym_nodes * 100 >= leaf_groups * 97,
        "{sym_nodes} symmetry nodes for {leaf_groups} groups"
    );
    assert!(
        unmatched_sub * 100 <= sym_nodes,
        "{unmatched_sub} sub-program groups kept apart"
    );
    assert!(copies > 0);
    summary
}

#[test]
fn real_programs_keep_their_own_facts() {
    let Some(dir) = data_dir() else { return };
    let files = sample(&dir, 37);
    assert!(files.len() > 300);
    check_real(&files);
}

/// The whole data (about 12k programs): `cargo test --release -- --ignored full_run`.
#[test]
#[ignore]
fn full_run_keeps_the_programs_facts() {
    let Some(dir) = data_dir() else { return };
    let files = sample(&dir, 1);
    assert_eq!(files.len(), 11922);
    let s = check_real(&files);
    assert_eq!(s.bbox_violations().1, 36291);
}

#[test]
fn real_chair_known_answer() {
    let Some(dir) = data_dir() else { return };
    let c = sa::convert_file(dir.join("chair/1277.txt"), "chair-1277", Some("chair")).unwrap();
    let s = &c.shape;
    // 4 legs (2 squeezed + 2 reflected), the seat, and a back of 1 + 5 translated slats.
    assert_eq!(s.parts.len(), 11);
    // Leg: block placed bottom-centre at (0.558, 0, 0.633) of the 0.737 x 1.465 x 0.875 bbox,
    // squeezed at (u, v) = (0.083, 0.08) of its 0.597 x 0.706 x 0.59 block.
    let x = -0.3685 + 0.558 * 0.737 - 0.2985 + 0.083 * 0.597;
    let z = -0.4375 + 0.633 * 0.875 - 0.295 + 0.08 * 0.59;
    assert!(has_box(
        s,
        Vec3::new(x, -0.7325 + 0.353, z),
        Vec3::new(0.099, 0.706, 0.094)
    ));
    let h = s.hierarchy.as_ref().unwrap();
    assert_eq!(
        h.type_counts().2,
        3,
        "two leg reflections and the slat translation"
    );
    assert!(h.nodes.iter().any(|n| matches!(
        n,
        Node::Sym {
            symmetry: Symmetry::Translate { count: 5, .. },
            ..
        }
    )));
}

#[test]
fn real_import_keeps_the_authors_split() {
    let Some(dir) = data_dir() else { return };
    // A data folder of 30 storage programs from each list, with the authors' split lists.
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("sa");
    let lists = dir.join("splits/storage");
    let val_text = std::fs::read_to_string(lists.join("val.txt")).unwrap();
    let val_ids: Vec<&str> = val_text
        .lines()
        .map(str::trim)
        .filter(|v| !v.is_empty())
        .collect();
    let val: std::collections::HashSet<&str> = val_ids.iter().copied().collect();
    let train = std::fs::read_to_string(lists.join("train.txt")).unwrap();
    let mut ids: Vec<&str> = train.lines().map(str::trim).take(30).collect();
    ids.extend(val_ids.iter().take(30));
    for id in &ids {
        let text = std::fs::read_to_string(dir.join("storage").join(format!("{id}.txt"))).unwrap();
        write(&data.join("storage").join(format!("{id}.txt")), &text);
    }
    for list in ["train.txt", "val.txt"] {
        write(
            &data.join("splits/storage").join(list),
            &std::fs::read_to_string(lists.join(list)).unwrap(),
        );
    }
    let r = sa::import(&data, &tmp.path().join("ds"), &ImportOptions::default()).unwrap();
    assert_eq!(r.index.shapes.len(), 60);
    assert!(r.index.skipped.is_empty());
    let mut test = 0;
    for e in &r.index.shapes {
        let stem = e.id.strip_prefix("storage-").unwrap();
        let want = if val.contains(stem) {
            Split::Test
        } else {
            Split::Train
        };
        assert_eq!(e.split, want, "{}", e.id);
        test += (want == Split::Test) as usize;
    }
    assert_eq!(test, 30);
    assert!(r.notes[0].starts_with("storage: 60 imported (30 train, 30 test), 0 skipped"));
    assert!(!r.notes.join("\n").contains("neither split list"));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn truncated_programs_fail_cleanly(cut in 0usize..CHAIR.len()) {
        let end = CHAIR.trim_end().len() - 1;
        let text = &CHAIR[..cut];
        let r = convert_text(text, Path::new("cut.txt"), "x", None, &BuildOptions::default());
        if cut < end {
            prop_assert!(r.is_err());
            prop_assert!(r.unwrap_err().message.starts_with("cut.txt: line"));
        }
    }

    #[test]
    fn flipped_bytes_never_panic(pos in 0usize..CHAIR.len(), byte in any::<u8>()) {
        let mut bytes = CHAIR.as_bytes().to_vec();
        bytes[pos] = byte;
        let text = String::from_utf8_lossy(&bytes);
        let _ = convert_text(&text, Path::new("flip.txt"), "x", None, &BuildOptions::default());
    }

}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn random_numbers_never_panic(values in proptest::collection::vec(-3.0f64..3.0, 40)) {
        // Replace every number of the program by a random one (negative and zero sizes too).
        let mut it = values.iter().cycle();
        let text: String = CHAIR
            .split_inclusive([',', '(', ')'])
            .map(|tok| {
                let t = tok.trim_end_matches([',', ')']).trim();
                if t.parse::<f64>().is_ok() && !t.contains('.') {
                    tok.to_string()
                } else if t.parse::<f64>().is_ok() {
                    tok.replace(t, &format!("{:.3}", it.next().unwrap()))
                } else {
                    tok.to_string()
                }
            })
            .collect();
        let _ = convert_text(&text, Path::new("num.txt"), "x", None, &BuildOptions::default());
    }
}

#[test]
fn wide_groups_stay_plain_parts() {
    // 900 copies: more instances than a symmetry node may have, so they stay separate parts.
    let text = "Assembly Program_0 {\n\tbbox = Cuboid(1.0, 1.0, 1.0, True)\n\tcube0 = Cuboid(0.001, 0.1, 0.1, True)\n\
        \tattach(cube0, bbox, 0.0, 0.5, 0.5, 0.0, 0.5, 0.5)\n\ttranslate(cube0, X, 900, 0.99)\n}\n";
    let c = convert_text(text, Path::new("w.txt"), "w", None, &BuildOptions::default()).unwrap();
    assert_eq!(c.shape.parts.len(), 901);
    assert_eq!((c.stats.invalid, c.stats.translate_nodes), (1, 0));
    assert_eq!(c.shape.hierarchy.as_ref().unwrap().type_counts(), (901, 900, 0));
    let last = c.shape.parts[900].obb.center.x;
    assert!((last - (-0.4995 + 0.99)).abs() < 1e-9, "{last}");
}
