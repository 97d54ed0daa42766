//! Dump a shape and its 5%-lowered copy (lower parts cut at the seat), for pictures.
use scores::bench::cross::{split_parts, CutRule};
use scores::bench::energy::lowered;
use scores::io::{load_shape, save_shape};
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let out = std::path::Path::new(&args[1]);
    for f in &args[2..] {
        let s = load_shape(f)?;
        let (_u, lower) = split_parts(&s, CutRule::Seat);
        let l = lowered(&s, &lower, 0.05 * s.diagonal());
        println!("{} lower {:?}", s.id, lower);
        save_shape(&s, out.join(format!("{}-a.json", s.id)))?;
        save_shape(&l, out.join(format!("{}-b.json", s.id)))?;
    }
    Ok(())
}
