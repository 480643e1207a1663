//! Property tests of COLMAP's text model files: every way tools write them (COLMAP itself with
//! its points lines, others without the empty ones, comments and blank lines anywhere between
//! records, CRLF endings, spaces in names) reads back exactly the model that was written, and a
//! header count that disagrees with the records is refused rather than trusted or ignored.

use proptest::prelude::*;
use std::fmt::Write as _;
use tcod_data::datasets::colmap::{read_cameras_text, read_images_text, ColmapImage};
use tcod_data::datasets::colmap_points::read_points_text;

/// What follows an image line.
#[derive(Clone, Debug)]
enum Points {
    /// No points line at all (writers other than COLMAP).
    Absent,
    /// COLMAP's empty line of an image without points.
    Empty,
    /// That many `X Y POINT3D_ID` triples.
    Triples(Vec<(f64, f64, i64)>),
}

/// How the file is laid out around the records.
#[derive(Clone, Debug)]
struct Layout {
    header: bool,
    crlf: bool,
    /// Per record boundary: insert a comment, a blank line, both or nothing.
    separators: Vec<u8>,
}

fn image() -> impl Strategy<Value = (ColmapImage, Points)> {
    let number = -1e3f64..1e3;
    let points = prop_oneof![
        Just(Points::Absent),
        Just(Points::Empty),
        prop::collection::vec((0.0f64..2e3, 0.0f64..2e3, -1i64..500), 1..5)
            .prop_map(Points::Triples),
    ];
    (
        (
            any::<u32>(),
            [
                number.clone(),
                number.clone(),
                number.clone(),
                number.clone(),
            ],
            [number.clone(), number.clone(), number],
        ),
        1u32..4,
        "[a-z0-9_]{1,8}( [a-z]{1,4})?\\.(jpg|png)",
        points,
    )
        .prop_map(|((id, quaternion, translation), camera_id, name, points)| {
            (
                ColmapImage {
                    id,
                    quaternion,
                    translation,
                    camera_id,
                    name,
                },
                points,
            )
        })
}

fn layout(records: usize) -> impl Strategy<Value = Layout> {
    (
        any::<bool>(),
        any::<bool>(),
        prop::collection::vec(0u8..4, records + 1),
    )
        .prop_map(|(header, crlf, separators)| Layout {
            header,
            crlf,
            separators,
        })
}

/// The separator lines of one boundary.
fn separator(out: &mut Vec<String>, kind: u8) {
    if kind & 1 != 0 {
        out.push("   # a comment, indented".into());
    }
    if kind & 2 != 0 {
        out.push(String::new());
    }
}

fn join(lines: &[String], crlf: bool) -> String {
    let end = if crlf { "\r\n" } else { "\n" };
    lines.iter().map(|l| format!("{l}{end}")).collect()
}

fn images_text(images: &[(ColmapImage, Points)], layout: &Layout, stated: usize) -> String {
    let mut lines = vec!["# Image list with two lines of data per image:".to_string()];
    if layout.header {
        lines.push(format!(
            "# Number of images: {stated}, mean observations per image: 1.5"
        ));
    }
    for (k, (image, points)) in images.iter().enumerate() {
        separator(&mut lines, layout.separators[k]);
        let [qw, qx, qy, qz] = image.quaternion;
        let [tx, ty, tz] = image.translation;
        lines.push(format!(
            "{} {qw} {qx} {qy} {qz} {tx} {ty} {tz} {} {}",
            image.id, image.camera_id, image.name
        ));
        match points {
            Points::Absent => {}
            Points::Empty => lines.push(String::new()),
            Points::Triples(triples) => {
                let mut line = String::new();
                for (x, y, id) in triples {
                    write!(line, "{x} {y} {id} ").unwrap();
                }
                lines.push(line);
            }
        }
    }
    separator(&mut lines, layout.separators[images.len()]);
    join(&lines, layout.crlf)
}

/// Unique ids, as COLMAP's are.
fn unique(mut images: Vec<(ColmapImage, Points)>) -> Vec<(ColmapImage, Points)> {
    let mut seen = std::collections::HashSet::new();
    images.retain(|(image, _)| seen.insert(image.id));
    images
}

fn records_and_layout() -> impl Strategy<Value = (Vec<(ColmapImage, Points)>, Layout)> {
    prop::collection::vec(image(), 1..12)
        .prop_map(unique)
        .prop_flat_map(|images| {
            let n = images.len();
            (Just(images), layout(n))
        })
}

fn write(text: &str, name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn images_read_back_whatever_the_points_lines_comments_and_blank_lines(
        (images, layout) in records_and_layout()
    ) {
        let text = images_text(&images, &layout, images.len());
        let (_dir, path) = write(&text, "images.txt");
        let read = read_images_text(&path).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        let expected: Vec<ColmapImage> = images.into_iter().map(|(image, _)| image).collect();
        prop_assert_eq!(read, expected, "{}", text);
    }

    #[test]
    fn a_header_count_that_disagrees_is_refused_naming_both_counts(
        (images, mut layout) in records_and_layout(),
        off in 1usize..3,
    ) {
        layout.header = true;
        let stated = images.len() + off;
        let text = images_text(&images, &layout, stated);
        let (_dir, path) = write(&text, "images.txt");
        let error = read_images_text(&path).unwrap_err().to_string();
        prop_assert!(error.contains(&format!("says {stated} images")), "{}", error);
        prop_assert!(error.contains(&format!("{} image lines", images.len())), "{}", error);
    }

    #[test]
    fn cameras_read_back_with_comments_and_blank_lines(
        sizes in prop::collection::vec((1usize..5000, 1usize..5000, 1.0f64..3e3), 1..5),
        layout in layout(5),
    ) {
        let mut lines = vec!["# Camera list with one line of data per camera:".to_string()];
        if layout.header {
            lines.push(format!("# Number of cameras: {}", sizes.len()));
        }
        for (k, (w, h, f)) in sizes.iter().enumerate() {
            separator(&mut lines, layout.separators[k]);
            lines.push(format!("{} PINHOLE {w} {h} {f} {f} {} {}", k + 1, *w as f64 / 2.0, *h as f64 / 2.0));
        }
        separator(&mut lines, layout.separators[sizes.len()]);
        let text = join(&lines, layout.crlf);
        let (_dir, path) = write(&text, "cameras.txt");
        let cameras = read_cameras_text(&path).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(cameras.len(), sizes.len());
        for (k, (w, h, f)) in sizes.iter().enumerate() {
            let camera = &cameras[&(k as u32 + 1)];
            prop_assert_eq!((camera.width, camera.height), (*w, *h));
            prop_assert_eq!(camera.params[0], *f);
        }
    }

    #[test]
    fn points_read_back_with_comments_and_blank_lines(
        points in prop::collection::vec(
            (-1e3f64..1e3, any::<[u8; 3]>(), prop::collection::vec((1u32..20, 0u32..100), 0..4)),
            1..10,
        ),
        layout in layout(10),
    ) {
        let mut lines = vec!["# 3D point list with one line of data per point:".to_string()];
        if layout.header {
            lines.push(format!("# Number of points: {}, mean track length: 2", points.len()));
        }
        for (k, (x, [r, g, b], track)) in points.iter().enumerate() {
            separator(&mut lines, layout.separators[k]);
            let mut line = format!("{} {x} {x} {x} {r} {g} {b} 0.5", k + 1);
            for (image, index) in track {
                write!(line, " {image} {index}").unwrap();
            }
            lines.push(line);
        }
        separator(&mut lines, layout.separators[points.len()]);
        let text = join(&lines, layout.crlf);
        let (_dir, path) = write(&text, "points3D.txt");
        let read = read_points_text(&path).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(read.len(), points.len());
        for (point, (x, colour, track)) in read.iter().zip(&points) {
            prop_assert_eq!(point.position, [*x; 3]);
            prop_assert_eq!(&point.colour, colour);
            prop_assert_eq!(&point.track, track);
        }
    }
}

/// The case of the issue: a model written without the empty points lines gave half its images.
#[test]
fn images_without_points_lines_give_every_image() {
    let mut text = String::from("# Number of images: 4, mean observations per image: 0\n");
    for id in 1..=4 {
        writeln!(text, "{id} 1 0 0 0 0 0 {id} 1 frame{id}.png").unwrap();
    }
    let (_dir, path) = write(&text, "images.txt");
    let images = read_images_text(&path).unwrap();
    let names: Vec<&str> = images.iter().map(|i| i.name.as_str()).collect();
    assert_eq!(
        names,
        ["frame1.png", "frame2.png", "frame3.png", "frame4.png"]
    );
}

#[test]
fn a_points_line_without_its_image_and_a_repeated_id_are_errors_naming_the_line() {
    let text = "1 1 0 0 0 0 0 0 1 a.png\n\n10.5 3.0 -1\n";
    let (_dir, path) = write(text, "images.txt");
    let error = read_images_text(&path).unwrap_err().to_string();
    assert!(
        error.contains("line 3") && error.contains("POINTS2D"),
        "{error}"
    );
    let text = "1 1 0 0 0 0 0 0 1 a.png\n1 1 0 0 0 0 0 0 1 b.png\n";
    let (_dir, path) = write(text, "images.txt");
    let error = read_images_text(&path).unwrap_err().to_string();
    assert!(error.contains("IMAGE_ID 1 appears twice"), "{error}");
}
