//! Pictures of the synthetic chair: depth order, shading, framing, layout, meshes, PNG files.

use scores::geom::{Obb, Symmetry};
use scores::io::export::Rgb;
use scores::render::{
    encode_png, render_items, render_shape, sample_chair, save_png, ColorBy, Geometry, RenderItem,
    RenderOptions, RgbImage, View, NO_SOURCE_COLOR, SOURCE_COLORS,
};
use scores::structure::{Node, Shape};

// Parts of the sample chair: 0 seat, 1 back, 2 leg, 3 arm, 4 arm support.
const SEAT: Rgb = [220, 30, 30];
const BACK: Rgb = [30, 200, 30];
const LEG: Rgb = [30, 30, 220];
const ARM: Rgb = [200, 30, 200];

#[derive(Debug, PartialEq, Eq, Clone, Copy)]
enum Class {
    Seat,
    Back,
    Leg,
    Arm,
    Other,
}

/// Which of the test colours a pixel shows (shading scales, lightening mixes toward white; both
/// keep the dominant channels).
fn class(p: [u8; 3]) -> Class {
    let [r, g, b] = p.map(|v| v as i32);
    if r > g + 40 && b > g + 40 {
        Class::Arm
    } else if r > g + 40 && r > b + 40 {
        Class::Seat
    } else if g > r + 40 && g > b + 40 {
        Class::Back
    } else if b > r + 40 && b > g + 40 {
        Class::Leg
    } else {
        Class::Other
    }
}

fn pixels(img: &RgbImage) -> impl Iterator<Item = (u32, u32, [u8; 3])> + '_ {
    (0..img.height).flat_map(move |y| (0..img.width).map(move |x| (x, y, img.get(x, y))))
}

fn count(img: &RgbImage, c: Class) -> usize {
    pixels(img).filter(|p| class(p.2) == c).count()
}

/// Mean row of the pixels of a class.
fn mean_y(img: &RgbImage, c: Class) -> f64 {
    let ys: Vec<f64> = pixels(img)
        .filter(|p| class(p.2) == c)
        .map(|p| p.1 as f64)
        .collect();
    assert!(!ys.is_empty(), "no {c:?} pixels");
    ys.iter().sum::<f64>() / ys.len() as f64
}

/// Bounds (x0, y0, x1, y1) of the pixels that are not background white.
fn ink_bounds(img: &RgbImage) -> (u32, u32, u32, u32) {
    pixels(img)
        .filter(|p| p.2 != [255; 3])
        .fold((u32::MAX, u32::MAX, 0, 0), |(a, b, c, d), (x, y, _)| {
            (a.min(x), b.min(y), c.max(x), d.max(y))
        })
}

fn test_colors() -> Vec<Rgb> {
    vec![SEAT, BACK, LEG, ARM, ARM]
}

fn opts(view: View) -> RenderOptions {
    RenderOptions {
        panel_width: 320,
        panel_height: 240,
        views: vec![view],
        supersample: 2,
        ..Default::default()
    }
}

fn draw(shape: &Shape, view: View, geometry: Geometry, folder: Option<&std::path::Path>) -> RgbImage {
    let item = RenderItem {
        colors: Some(test_colors()),
        ..RenderItem::new(shape, folder)
    };
    render_items(
        &[item],
        &RenderOptions {
            geometry,
            ..opts(view)
        },
    )
    .unwrap()
}

#[test]
fn top_view_hides_the_legs_under_the_seat() {
    let img = draw(&sample_chair(), View::Top, Geometry::Auto, None);
    assert_eq!(count(&img, Class::Leg), 0, "legs are under the seat");
    assert!(count(&img, Class::Seat) > 5000);
    assert!(count(&img, Class::Back) > 500);
    assert!(count(&img, Class::Arm) > 500);
}

#[test]
fn front_view_stacks_back_seat_legs() {
    let img = draw(&sample_chair(), View::Front, Geometry::Auto, None);
    let (back, seat, legs) = (
        mean_y(&img, Class::Back),
        mean_y(&img, Class::Seat),
        mean_y(&img, Class::Leg),
    );
    assert!(
        back < seat && seat < legs,
        "back {back}, seat {seat}, legs {legs}"
    );
    // The back hides most of the arms' inner halves but the arm supports stand beside it.
    assert!(count(&img, Class::Arm) > 100);
}

#[test]
fn three_quarter_view_shows_seat_top_back_and_legs_with_distinct_shades() {
    let img = draw(&sample_chair(), View::ThreeQuarter, Geometry::Auto, None);
    for c in [Class::Seat, Class::Back, Class::Leg, Class::Arm] {
        assert!(count(&img, c) > 300, "{c:?}: {}", count(&img, c));
    }
    // The seat's top and front faces show as two large areas of different brightness.
    let mut shades = std::collections::HashMap::new();
    for (_, _, p) in pixels(&img).filter(|p| class(p.2) == Class::Seat) {
        *shades.entry(p).or_insert(0usize) += 1;
    }
    let mut big: Vec<([u8; 3], usize)> = shades.into_iter().filter(|s| s.1 > 300).collect();
    big.sort_by_key(|s| std::cmp::Reverse(s.1));
    assert!(big.len() >= 2, "{big:?}");
    let top = big[0].0[0] as i32; // the top face is the biggest and the brightest
    assert!(big[1..].iter().all(|s| (s.0[0] as i32) < top - 15), "{big:?}");
    // Legs: below the seat.
    assert!(mean_y(&img, Class::Leg) > mean_y(&img, Class::Seat));
}

#[test]
fn framing_fills_the_panel_inside_the_margin() {
    let img = draw(&sample_chair(), View::Front, Geometry::Auto, None);
    let (x0, y0, x1, y1) = ink_bounds(&img);
    // The chair is taller than wide in the front view: height is the limit.
    let h = (y1 - y0 + 1) as f64 / img.height as f64;
    assert!(h > 0.85 && h < 0.9, "height share {h}");
    assert!(x0 > 5 && y0 > 5 && x1 < img.width - 6 && y1 < img.height - 6);
    // Centered.
    let cx = (x0 + x1) as f64 / 2.0;
    assert!((cx - img.width as f64 / 2.0).abs() < 2.0, "{cx}");
}

#[test]
fn implied_copies_are_lighter() {
    let img = draw(&sample_chair(), View::Front, Geometry::Auto, None);
    // Front view: the generator leg (+z) appears on the left, its mirror copy on the right.
    let legs: Vec<(u32, u32, [u8; 3])> = pixels(&img).filter(|p| class(p.2) == Class::Leg).collect();
    let mid = img.width / 2;
    let mean_red = |left: bool| {
        let v: Vec<f64> = legs
            .iter()
            .filter(|p| (p.0 < mid) == left)
            .map(|p| p.2[0] as f64)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    assert!(mean_red(false) > mean_red(true) + 20.0);
}

/// The chair scaled by `k` about the origin.
fn scaled(shape: &Shape, k: f64) -> Shape {
    let mut s = shape.clone();
    for p in &mut s.parts {
        p.obb = Obb::from_frame(p.obb.center * k, p.obb.lengths * k, p.obb.axes[0], p.obb.axes[1]);
    }
    if let Some(h) = &mut s.hierarchy {
        for n in &mut h.nodes {
            if let Node::Sym {
                symmetry: Symmetry::Reflect { point, .. },
                ..
            } = n
            {
                *point *= k;
            }
        }
    }
    s.id = format!("{}-x{k}", s.id);
    s
}

#[test]
fn rows_share_one_scale_per_view() {
    let big = sample_chair();
    let small = scaled(&big, 0.5);
    let items = [RenderItem::new(&big, None), RenderItem::new(&small, None)];
    let o = RenderOptions {
        views: View::standard(3),
        ..opts(View::Front)
    };
    let img = render_items(&items, &o).unwrap();
    assert_eq!((img.width, img.height), (3 * 320, 2 * 240));
    let panel = |row: u32, col: u32| {
        let mut p = RgbImage::filled(320, 240, [255; 3]);
        for y in 0..240 {
            for x in 0..320 {
                p.put(x as i64, y as i64, img.get(col * 320 + x, row * 240 + y));
            }
        }
        p
    };
    for col in 0..3 {
        let (a, b) = (ink_bounds(&panel(0, col)), ink_bounds(&panel(1, col)));
        let ratio = (b.3 - b.1 + 1) as f64 / (a.3 - a.1 + 1) as f64;
        assert!((ratio - 0.5).abs() < 0.03, "view {col}: {ratio}");
    }
    // Fitted one by one, both fill their panels alike.
    let each = render_items(&items, &RenderOptions { fit_each: true, ..o }).unwrap();
    let height = |row: u32| {
        let rows: Vec<u32> = (0..240)
            .filter(|&y| (0..320).any(|x| each.get(x, row * 240 + y) != [255; 3]))
            .collect();
        rows.len() as f64
    };
    assert!(
        (height(1) / height(0) - 1.0).abs() < 0.02,
        "{} {}",
        height(0),
        height(1)
    );
}

#[test]
fn provenance_colours_sources_and_synthesized_parts() {
    let chair = sample_chair();
    let o = RenderOptions {
        color_by: ColorBy::Provenance {
            sources: vec!["chair-a".into(), "chair-b".into()],
        },
        edges: false,
        supersample: 1,
        ..opts(View::ThreeQuarter)
    };
    let img = render_shape(&chair, None, &o).unwrap();
    // Hue of a pixel equals the hue of a colour when it is a scaled copy of it.
    let same_hue = |p: [u8; 3], c: Rgb| {
        let k = p.iter().map(|&v| v as f64).sum::<f64>() / c.iter().map(|&v| v as f64).sum::<f64>();
        (0..3).all(|i| (p[i] as f64 - c[i] as f64 * k).abs() < 4.0)
    };
    for c in [SOURCE_COLORS[0], SOURCE_COLORS[1], NO_SOURCE_COLOR] {
        let n = pixels(&img).filter(|p| same_hue(p.2, c)).count();
        assert!(n > 300, "{c:?}: {n}");
    }
}

#[test]
fn meshes_replace_boxes_and_both_adds_wireframes() {
    let dir = tempfile::tempdir().unwrap();
    // A small diamond in place of the seat box: from above it no longer hides the legs.
    std::fs::write(
        dir.path().join("seat.obj"),
        "v 0.1 0.45 0\nv -0.1 0.45 0\nv 0 0.45 0.1\nv 0 0.45 -0.1\nv 0 0.5 0\nv 0 0.4 0\n\
         f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6\n",
    )
    .unwrap();
    let mut chair = sample_chair();
    chair.parts[0].mesh = Some("seat.obj".into());
    let boxes = draw(&chair, View::Top, Geometry::Boxes, Some(dir.path()));
    let meshes = draw(&chair, View::Top, Geometry::Auto, Some(dir.path()));
    let both = draw(&chair, View::ThreeQuarter, Geometry::Both, Some(dir.path()));
    let meshes_34 = draw(&chair, View::ThreeQuarter, Geometry::Auto, Some(dir.path()));
    assert_eq!(count(&boxes, Class::Leg), 0);
    assert!(count(&meshes, Class::Leg) > 100);
    assert!(count(&boxes, Class::Seat) > 4 * count(&meshes, Class::Seat));
    // The seat box outline (dark red) shows only with wireframes.
    let dark_red = |img: &RgbImage| {
        pixels(img)
            .filter(|p| p.2[0] > 90 && p.2[0] < 160 && p.2[1] < 40 && p.2[2] < 40)
            .count()
    };
    let (with, without) = (dark_red(&both), dark_red(&meshes_34));
    assert!(with > 4 * without && with > 150, "{with} {without}");
    // A missing mesh is an error naming it.
    chair.parts[0].mesh = Some("gone.obj".into());
    let err = render_shape(&chair, Some(dir.path()), &opts(View::Top)).unwrap_err();
    assert!(err.to_string().contains("gone.obj"), "{err}");
}

#[test]
fn png_file_round_trips_into_new_folder() {
    let img = render_shape(&sample_chair(), None, &opts(View::ThreeQuarter)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a/b/chair.png");
    save_png(&img, &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes, encode_png(&img).unwrap());
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (320, 240));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(&buf[..info.buffer_size()], &img.pixels[..]);
}

#[test]
fn bad_options_are_errors() {
    let chair = sample_chair();
    let bad = [
        RenderOptions {
            panel_width: 0,
            ..opts(View::Top)
        },
        RenderOptions {
            views: vec![],
            ..opts(View::Top)
        },
        RenderOptions {
            supersample: 0,
            ..opts(View::Top)
        },
        RenderOptions {
            edge_width: f32::NAN,
            ..opts(View::Top)
        },
        RenderOptions {
            panel_width: 9000,
            views: View::standard(2),
            ..opts(View::Top)
        },
    ];
    for o in bad {
        assert!(render_shape(&chair, None, &o).is_err(), "{o:?}");
    }
    assert!(render_items(&[], &opts(View::Top)).is_err());
    let mut broken = chair.clone();
    broken.parts.clear();
    assert!(render_shape(&broken, None, &opts(View::Top)).is_err());
}

mod robustness {
    use super::*;
    use proptest::prelude::*;
    use scores::geom::Vec3;
    use scores::structure::Part;

    fn any_box() -> impl Strategy<Value = Obb> {
        let coord = prop_oneof![-1e6f64..1e6, Just(0.0), Just(1e150), Just(-1e150)];
        let len = prop_oneof![1e-9f64..10.0, Just(1e-9), Just(1e150)];
        (
            [coord.clone(), coord.clone(), coord],
            [len.clone(), len.clone(), len],
            -3.0f64..3.0,
            -3.0f64..3.0,
        )
            .prop_map(|(c, l, a, b)| {
                let r = nalgebra::Rotation3::from_euler_angles(a, b, a * b);
                Obb::from_frame(Vec3::from(c), Vec3::from(l), r * Vec3::x(), r * Vec3::y())
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn any_boxes_render_without_panic(boxes in proptest::collection::vec(any_box(), 1..6)) {
            let shape = Shape::new("p", boxes.into_iter().map(Part::from_obb).collect(), None);
            let o = RenderOptions {
                panel_width: 48,
                panel_height: 32,
                views: View::standard(4),
                supersample: 2,
                captions: true,
                geometry: Geometry::Both,
                ..Default::default()
            };
            // Boxes beyond the coordinate limit are refused by name; the rest render.
            let beyond = shape.parts.iter().any(|p| {
                p.obb.center.iter().chain(p.obb.lengths.iter()).any(|v| v.abs() > scores::geom::obb::MAX_COORDINATE)
            });
            match render_shape(&shape, None, &o) {
                Ok(img) => prop_assert_eq!((img.width, img.height), (4 * 48, 32)),
                Err(e) => prop_assert!(beyond && e.to_string().contains("at most"), "{}", e),
            }
        }
    }
}
