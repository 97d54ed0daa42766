use scores::io::export::ensure_not_input;
use scores::io::load_shape;
use scores::render::{render_items, save_png, ColorBy, Front, Geometry, RenderItem, RenderOptions, View};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ColorArg {
    /// One palette colour per part.
    Part,
    /// By source shape: A red, B green, ...; parts without one blue.
    Provenance,
}

#[derive(clap::Args)]
pub struct Args {
    /// Shape JSON files; several are drawn one row each (e.g. sources and result).
    #[arg(required = true)]
    shapes: Vec<PathBuf>,
    /// Output PNG file (its folder is created).
    #[arg(short, long)]
    out: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    force: bool,
    /// Number of views side by side: 3/4, front, side, top.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=4))]
    views: u8,
    /// How to colour parts.
    #[arg(long, value_enum, default_value_t = ColorArg::Part)]
    color_by: ColorArg,
    /// Source shape ids in colour order for --color-by provenance (comma separated; default:
    /// order of first appearance).
    #[arg(long, value_delimiter = ',')]
    sources: Vec<String>,
    /// Size of each view panel in pixels, WxH.
    #[arg(long, default_value = "800x600", value_parser = parse_size)]
    size: (u32, u32),
    /// Draw boxes even where parts have meshes.
    #[arg(long, conflicts_with = "both")]
    boxes: bool,
    /// Draw part meshes plus every box as a wireframe.
    #[arg(long)]
    both: bool,
    /// Do not outline box edges.
    #[arg(long)]
    no_edges: bool,
    /// Write the shape id and view name in each panel.
    #[arg(long)]
    captions: bool,
    /// Scale each shape to fill its panel (default: one scale per view, to compare sizes).
    #[arg(long)]
    fit_each: bool,
    /// Anti-aliasing: supersampling factor per axis (1-8).
    #[arg(long, default_value_t = 3)]
    supersample: u32,
    /// Direction the shapes' front faces: +x (GRASS chairs), -x, +z or -z.
    #[arg(long, default_value = "+x", value_parser = parse_front, allow_hyphen_values = true)]
    front: Front,
    /// Azimuth of the first view in degrees from the front toward the shape's right (default 35).
    #[arg(long, allow_hyphen_values = true)]
    azimuth: Option<f64>,
    /// Elevation of the first view in degrees (default 25).
    #[arg(long, allow_hyphen_values = true)]
    elevation: Option<f64>,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?} is not WxH (e.g. 800x600)"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("{v:?} in {s:?} is not a whole number"))
    };
    Ok((num(w)?, num(h)?))
}

fn parse_front(s: &str) -> Result<Front, String> {
    Front::parse(s).ok_or_else(|| format!("{s:?} is not one of +x, -x, +z, -z"))
}

/// Folder of a shape file, for its part meshes.
pub fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let is_png = args
        .out
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !is_png {
        anyhow::bail!("{}: the output file name must end in .png", args.out.display());
    }
    for (name, v) in [("--azimuth", args.azimuth), ("--elevation", args.elevation)] {
        if v.is_some_and(|v| !v.is_finite()) {
            anyhow::bail!("{name} must be a finite number of degrees");
        }
    }
    ensure_not_input(&args.out, &args.shapes)?;
    let inputs: Vec<&std::path::Path> = args.shapes.iter().map(PathBuf::as_path).collect();
    scores::io::staged::check_new_file(&args.out, args.force, &inputs)?;
    let shapes = args
        .shapes
        .iter()
        .map(load_shape)
        .collect::<Result<Vec<_>, _>>()?;
    let folders: Vec<PathBuf> = args.shapes.iter().map(|p| folder_of(p)).collect();
    let mut views = View::standard(args.views as usize);
    if args.azimuth.is_some() || args.elevation.is_some() {
        views[0] = View::Custom {
            azimuth: args.azimuth.unwrap_or(35.0),
            elevation: args.elevation.unwrap_or(25.0),
        };
    }
    let opts = RenderOptions {
        panel_width: args.size.0,
        panel_height: args.size.1,
        views,
        front: args.front,
        color_by: match args.color_by {
            ColorArg::Part => ColorBy::Part,
            ColorArg::Provenance => ColorBy::Provenance {
                sources: args.sources.clone(),
            },
        },
        geometry: if args.boxes {
            Geometry::Boxes
        } else if args.both {
            Geometry::Both
        } else {
            Geometry::Auto
        },
        edges: !args.no_edges,
        supersample: args.supersample,
        captions: args.captions,
        fit_each: args.fit_each,
        ..Default::default()
    };
    let items: Vec<RenderItem> = shapes
        .iter()
        .zip(&folders)
        .map(|(s, f)| RenderItem::new(s, Some(f.as_path())))
        .collect();
    let img = render_items(&items, &opts)?;
    save_png(&img, &args.out)?;
    println!(
        "wrote {} ({}x{}, {} shape(s), {} view(s))",
        args.out.display(),
        img.width,
        img.height,
        shapes.len(),
        opts.views.len()
    );
    Ok(())
}
