//! The seams behind one source's group motion: for two shapes, parts of each, B's offset and a
//! part to remove first (as a stacked-slab removal would), every matched seam and the motion
//! the solve gives. `cargo run --release --example seam_probe -- A.json a,b,c B.json d,e dx,dy,dz [remove]`
use scores::compose::attach::{attach, seam_matches};
use scores::compose::edits::{apply, Edit, EditKind};
use scores::compose::{assemble, Source};
use scores::geom::Vec3;
use scores::io::load_shape;

fn list(s: &str) -> Vec<usize> {
    s.split(',').filter_map(|x| x.parse().ok()).collect()
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(
        args.len() >= 5,
        "usage: seam_probe A.json parts B.json parts dx,dy,dz [remove]"
    );
    let (a, b) = (load_shape(&args[0])?, load_shape(&args[2])?);
    let off: Vec<f64> = args[4].split(',').filter_map(|x| x.parse().ok()).collect();
    let sources = [
        Source {
            parts: Some(list(&args[1])),
            ..Source::whole(&a)
        },
        Source {
            parts: Some(list(&args[3])),
            offset: Vec3::new(off[0], off[1], off[2]),
            ..Source::whole(&b)
        },
    ];
    let assembly = assemble(&sources)?;
    let mut shape = assembly.shape.clone();
    if let Some(r) = args.get(5) {
        let part = r.parse()?;
        shape = apply(
            &shape,
            &Edit {
                kind: EditKind::Remove { part },
                evidence: 1.0,
            },
        )?;
    }
    let att = &assembly.attachment;
    let placed = shape.placed_boxes();
    for m in seam_matches(&shape, att) {
        let s = &att.seams[m.seam];
        let c = &placed[m.counterpart];
        println!(
            "seam {:2}: src {} part {:?} lost {:?} (len {:.3?}) -> counterpart part {:?} (len {:.3?}) w {:.2} p {:.3?} q {:.3?}",
            m.seam, s.source, s.part.part, s.lost_part.part, s.lost.lengths.as_slice(), shape.parts[c.part].provenance.as_ref().map(|p| p.part), c.obb.lengths.as_slice(), m.weight, m.p.as_slice(), m.q.as_slice()
        );
    }
    let report = attach(&mut shape, att);
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
