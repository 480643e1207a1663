//! Pictures for people: layout of the labelled frame pictures, colour bars that match the
//! panels, the comparison video read back frame by frame with one colour scale throughout,
//! and the labelled EPI picture. Set TCOD_PICTURES_DIR to keep the pictures for a look.

use std::path::Path;

use tcod_geometry::{DepthMap, Image};
use tcod_metrics::epi::EpiSlices;
use tcod_pictures::animation::read_animated_png;
use tcod_pictures::colour_bar::{colour_bar_width, strip_placement};
use tcod_pictures::contact_sheet::{CAPTION_HEIGHT, GAP, TITLE_HEIGHT};
use tcod_pictures::epi::{epi_panels, epi_picture, epi_range};
use tcod_pictures::panels::{
    colourise_depth, comparison_frame, depth_picture, weights_picture, DepthMaps, DepthRange,
    FrameConsistency, Layout, PanelScale, MIN_PANEL_WIDTH,
};
use tcod_pictures::video::{ComparisonVideo, VideoSettings};

const W: usize = 64;
const H: usize = 48;

/// A slanted plane sliding right by 2 px per frame, a hole in the corner.
fn depth(t: usize) -> DepthMap {
    Image::from_fn(W, H, 1, |x, y, _| {
        if x < 4 && y < 4 {
            0.0
        } else {
            1.0 + 0.05 * ((x + 2 * t) % W) as f32 + 0.01 * y as f32
        }
    })
}

fn colour(t: usize) -> Image<f32> {
    Image::from_fn(W, H, 3, |x, y, c| {
        (((x + 2 * t) * 3 + y * 5 + c * 40) % 255) as f32 / 255.0
    })
}

fn region(image: &Image<u8>, (x, y): (usize, usize), (w, h): (usize, usize)) -> Image<u8> {
    Image::from_fn(w, h, 3, |i, j, c| image.get(x + i, y + j, c))
}

fn keep(picture: &Image<u8>, name: &str) {
    if let Some(dir) = std::env::var_os("TCOD_PICTURES_DIR") {
        let path = Path::new(&dir).join(name);
        tcod_data::formats::rgb::write_rgb8(&path, picture).unwrap();
    }
}

const RANGE: DepthRange = DepthRange {
    near: 1.0,
    far: 4.6,
};

/// The strip of the colour bar at `layout.bars[bar]` runs from the colour of `high` on top to
/// that of `low` at the bottom.
fn assert_bar_ends(picture: &Image<u8>, layout: &Layout, bar: usize, low: [u8; 3], high: [u8; 3]) {
    let (bx, by) = layout.bars[bar];
    let bar_height = layout.size.1 - by - GAP;
    let scale = RANGE.scale();
    let strip = strip_placement(&scale, bar_height, CAPTION_HEIGHT);
    let x = bx + strip.left + strip.width / 2;
    assert_eq!(picture.pixel(x, by + strip.top), &high, "top of the bar");
    assert_eq!(
        picture.pixel(x, by + strip.top + strip.height - 1),
        &low,
        "bottom of the bar"
    );
}

#[test]
fn a_depth_picture_names_its_panels_and_shares_one_colour_bar() {
    let (input, output, truth) = (depth(0), depth(1), depth(2));
    let rgb = colour(0);
    let maps = DepthMaps {
        rgb: &rgb,
        input: &input,
        prior: Some(&output),
        output: &output,
        truth: Some(&truth),
    };
    let (picture, layout) = depth_picture(&maps, RANGE, "frame 000000 (1 of 1)");
    keep(&picture, "depth_picture.png");
    // 64 px frames are enlarged to ≥ MIN_PANEL_WIDTH: 4× = 256 px.
    let scale = PanelScale::for_row(W, 5);
    assert_eq!(scale, PanelScale::Enlarge(4));
    let (pw, ph) = scale.size((W, H));
    assert!(pw >= MIN_PANEL_WIDTH);
    assert_eq!(layout.panels.len(), 5);
    for (i, &(x, y)) in layout.panels.iter().enumerate() {
        assert_eq!(x, GAP + i * (pw + GAP), "panel {i} left to right");
        assert_eq!(
            y,
            TITLE_HEIGHT + GAP + CAPTION_HEIGHT,
            "below title and caption"
        );
    }
    let bar_width = colour_bar_width(&RANGE.scale());
    assert_eq!(
        picture.size(),
        (
            GAP + 5 * (pw + GAP) + bar_width + GAP,
            TITLE_HEIGHT + GAP + CAPTION_HEIGHT + ph + GAP
        )
    );
    assert_eq!(layout.size, picture.size());
    // Each depth panel is its map in the shared scale, enlarged.
    for (i, map) in [(1, &input), (2, &output), (3, &output), (4, &truth)] {
        let expected = scale.apply(&colourise_depth(map, RANGE));
        assert_eq!(
            region(&picture, layout.panels[i], (pw, ph)),
            expected,
            "panel {i}"
        );
    }
    // The bar's ends are the colours of the range's ends, as in the panels: the nearest
    // valid depth of the input (1.0 = near) is the bar's bottom colour.
    let near = RANGE.scale().colour(RANGE.near);
    let far = RANGE.scale().colour(RANGE.far);
    assert_bar_ends(&picture, &layout, 0, near, far);
    let (x0, y0) = layout.panels[1];
    // Pixel (4, 0) of the input holds depth 1.2; (0, 0) is a hole: black.
    assert_eq!(picture.pixel(x0, y0), &[0, 0, 0]);
    assert_eq!(
        picture.pixel(x0 + 4 * 4, y0),
        &RANGE.scale().colour(input.get(4, 0, 0))
    );
    // The caption bar above a panel holds light text.
    let caption = region(&picture, (x0, y0 - CAPTION_HEIGHT), (pw, CAPTION_HEIGHT));
    assert!(
        caption.data().iter().any(|&v| v > 150),
        "a caption is drawn"
    );
}

#[test]
fn a_weights_picture_has_one_bar_when_beta_is_normalised_and_two_otherwise() {
    let alpha = Image::from_fn(W, H, 1, |x, _, _| x as f32 / (W - 1) as f32);
    let (one, _) = weights_picture(&alpha, &alpha, &alpha, 1.0, "weights");
    let beta = alpha.map(|a| a * 5.0);
    let (two, layout) = weights_picture(&alpha, &beta, &alpha, 5.0, "weights");
    keep(&two, "weights_picture.png");
    assert_eq!(layout.bars.len(), 2);
    assert!(two.width() > one.width());
    // α's right edge (1) and β's (5 of 5) are both the top colour of their own scales.
    let (pw, _) = PanelScale::for_row(W, 3).size((W, H));
    let (ax, ay) = layout.panels[0];
    let (bx, by) = layout.panels[1];
    assert_eq!(two.pixel(ax + pw - 1, ay), two.pixel(bx + pw - 1, by));
    assert_eq!(two.pixel(ax + pw - 1, ay), &[254, 232, 37], "viridis at 1");
}

#[test]
fn the_comparison_video_reads_back_with_one_colour_scale_for_all_frames() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("comparison.png");
    let frames = 4;
    let settings = VideoSettings {
        frames,
        fps: 8.0,
        range: RANGE,
        frame_size: (W, H),
        truth: true,
        output_label: "fused depth d_o".into(),
    };
    let mut video = ComparisonVideo::create(&path, None, settings).unwrap();
    // The scene's exact flow: frame t+1 shows at x − 2 what frame t shows at x.
    let flow = Image::from_fn(W, H, 2, |_, _, c| if c == 0 { -2.0 } else { 0.0 });
    let mut captions = Vec::new();
    for t in 0..frames {
        // The output is steady (the same depth every frame), the input moves.
        let shown = video
            .push(
                &colour(t),
                &depth(t),
                &depth(0),
                Some(&depth(0)),
                (t > 0).then_some(&flow),
            )
            .unwrap();
        captions.push(shown);
    }
    let files = video.finish().unwrap();
    assert_eq!(files.animation, path);
    assert_eq!(captions[0], FrameConsistency::default(), "no pair yet");
    // Along the exact flow the sliding input warps onto itself except where the pattern
    // wraps; the steady output, warped along the scene's motion, does not.
    let later = captions[2];
    assert!(later.input.unwrap() < later.output.unwrap(), "{later:?}");

    let animation = read_animated_png(&path).unwrap();
    assert_eq!(animation.frames.len(), frames);
    assert!((animation.frame_seconds - 0.13).abs() < 0.011);
    let scale = PanelScale::for_row(W, 4);
    let (first, layout) = comparison_frame(
        &colour(0),
        &depth(0),
        &depth(0),
        Some(&depth(0)),
        RANGE,
        scale,
        "fused depth d_o",
        (0, frames),
        FrameConsistency::default(),
    );
    assert_eq!(animation.frames[0], first, "frame 0 as composed");
    keep(&animation.frames[2], "comparison_frame.png");
    let (pw, ph) = scale.size((W, H));
    for (t, frame) in animation.frames.iter().enumerate() {
        assert_eq!(frame.size(), first.size(), "frame {t}");
        // The steady output and truth panels and the colour bar do not change at all.
        for panel in [2, 3] {
            assert_eq!(
                region(frame, layout.panels[panel], (pw, ph)),
                region(&first, layout.panels[panel], (pw, ph)),
                "panel {panel} of frame {t}"
            );
        }
        let bar = layout.bars[0];
        let bar_size = (first.width() - bar.0, first.height() - bar.1);
        assert_eq!(region(frame, bar, bar_size), region(&first, bar, bar_size));
        // The moving input is coloured by the same scale in every frame.
        assert_eq!(
            region(frame, layout.panels[1], (pw, ph)),
            scale.apply(&colourise_depth(&depth(t), RANGE)),
            "input of frame {t}"
        );
    }
    // The caption (frame counter) differs between frames.
    assert_ne!(
        region(&animation.frames[0], (0, 0), (first.width(), TITLE_HEIGHT)),
        region(&animation.frames[1], (0, 0), (first.width(), TITLE_HEIGHT))
    );
}

#[test]
fn a_video_refuses_frames_of_another_size() {
    let dir = tempfile::tempdir().unwrap();
    let settings = VideoSettings {
        frames: 2,
        fps: 8.0,
        range: RANGE,
        frame_size: (W, H),
        truth: false,
        output_label: "fused".into(),
    };
    let mut video = ComparisonVideo::create(&dir.path().join("v.png"), None, settings).unwrap();
    let small = Image::new(W / 2, H, 1);
    let error = video
        .push(&colour(0), &small, &depth(0), None, None)
        .unwrap_err();
    assert!(error.to_string().contains("input depth"), "{error}");
}

#[test]
fn the_epi_picture_names_its_bands_and_row() {
    let mut slices = EpiSlices::new(20);
    for t in 0..6 {
        slices.push(&depth(t), &depth(0), &depth(0)).unwrap();
    }
    let (picture, layout) = epi_picture(&slices, 4, "fused depth d_o").unwrap();
    keep(&picture, "epi_picture.png");
    assert_eq!(layout.panels.len(), 3);
    let stretch = MIN_PANEL_WIDTH.div_ceil(W);
    let band = (W * stretch, 6 * 4);
    let bands = epi_panels(&slices, epi_range(&slices), 4).unwrap();
    for (i, &(x, y)) in layout.panels.iter().enumerate() {
        assert_eq!(x, GAP);
        if i > 0 {
            assert_eq!(
                y,
                layout.panels[i - 1].1 + band.1 + GAP + CAPTION_HEIGHT,
                "stacked"
            );
        }
        let expected = Image::from_fn(band.0, band.1, 3, |bx, by, c| {
            bands[i].get(bx / stretch, by, c)
        });
        assert_eq!(region(&picture, (x, y), band), expected, "band {i}");
    }
    // At least two title lines above the bands (wrapped to the picture's width).
    let titles = layout.panels[0].1 - GAP - CAPTION_HEIGHT;
    assert!(
        titles.is_multiple_of(TITLE_HEIGHT) && titles >= 2 * TITLE_HEIGHT,
        "{titles}"
    );
    let range = epi_range(&slices);
    let (low, high) = (range.near, range.far);
    let scale = range.scale();
    let (bx, by) = layout.bars[0];
    let strip = strip_placement(&scale, picture.height() - by - GAP, CAPTION_HEIGHT);
    let x = bx + strip.left + 1;
    assert_eq!(picture.pixel(x, by + strip.top), &scale.colour(high));
    assert_eq!(
        picture.pixel(x, by + strip.top + strip.height - 1),
        &scale.colour(low)
    );
}
