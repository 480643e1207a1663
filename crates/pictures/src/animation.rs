//! Animations that open anywhere: animated PNG (APNG; every current browser plays it, other
//! viewers show its first frame) written frame by frame through the `png` crate, lossless so
//! the colours of a frame are exactly those of its picture (a GIF's 256-colour palettes would
//! add a flicker of their own); and MP4 through an `ffmpeg` found on PATH.
//!
//! Both are written beside their path through tcod-data's [`StagedFile`] and renamed when
//! complete, so a run that fails midway never leaves a truncated file under the final name.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

use tcod_data::formats::StagedFile;
use tcod_geometry::Image;

use crate::error::PictureError;

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> PictureError + '_ {
    move |source| PictureError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The delay of one frame at `fps` as a fraction of a second (APNG's fcTL fields).
fn frame_delay(fps: f32) -> (u16, u16) {
    // Hundredths of a second, as browsers honour them.
    let hundredths = (100.0 / fps).round().clamp(1.0, u16::MAX as f32) as u16;
    (hundredths, 100)
}

/// An animated PNG being written, one RGB frame at a time, all of one size.
pub struct AnimatedPng {
    path: PathBuf,
    staged: StagedFile,
    writer: png::Writer<BufWriter<File>>,
    size: (usize, usize),
    announced: usize,
    written: usize,
}

impl AnimatedPng {
    /// Starts an animation of `frames` frames of `width × height` at `fps` frames per second,
    /// looping forever.
    pub fn create(
        path: &Path,
        width: usize,
        height: usize,
        frames: usize,
        fps: f32,
    ) -> Result<Self, PictureError> {
        if frames == 0 || !(fps > 0.0 && fps.is_finite()) {
            return Err(PictureError::BadSettings { frames, fps });
        }
        let staged = StagedFile::new(path);
        let file = File::create(staged.path()).map_err(io_error(staged.path()))?;
        let encode = |source| PictureError::Encode {
            path: path.to_path_buf(),
            source,
        };
        let mut encoder = png::Encoder::new(BufWriter::new(file), width as u32, height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Fast);
        encoder.set_animated(frames as u32, 0).map_err(encode)?;
        let (numerator, denominator) = frame_delay(fps);
        encoder
            .set_frame_delay(numerator, denominator)
            .map_err(encode)?;
        let writer = encoder.write_header().map_err(encode)?;
        Ok(Self {
            path: path.to_path_buf(),
            staged,
            writer,
            size: (width, height),
            announced: frames,
            written: 0,
        })
    }

    /// Appends the next frame (RGB, the animation's size).
    pub fn push(&mut self, frame: &Image<u8>) -> Result<(), PictureError> {
        if frame.size() != self.size || frame.channels() != 3 {
            return Err(PictureError::FrameSize {
                path: self.path.clone(),
                frame: self.written,
                expected: self.size,
                found: frame.size(),
            });
        }
        if self.written == self.announced {
            return Err(PictureError::Format {
                path: self.path.clone(),
                what: format!("more than the {} announced frames", self.announced),
            });
        }
        self.writer
            .write_image_data(frame.data())
            .map_err(|source| PictureError::Encode {
                path: self.path.clone(),
                source,
            })?;
        self.written += 1;
        Ok(())
    }

    /// Completes the file (every announced frame must have been pushed) and gives it its name.
    pub fn finish(self) -> Result<PathBuf, PictureError> {
        if self.written != self.announced {
            // Dropping the staged file removes it.
            return Err(PictureError::MissingFrames {
                path: self.path,
                written: self.written,
                announced: self.announced,
            });
        }
        self.writer
            .finish()
            .map_err(|source| PictureError::Encode {
                path: self.path.clone(),
                source,
            })?;
        self.staged
            .commit()
            .map_err(|(path, source)| PictureError::Io { path, source })?;
        Ok(self.path)
    }
}

/// The frames of an animated PNG, as read back.
#[derive(Clone, Debug)]
pub struct Animation {
    pub frames: Vec<Image<u8>>,
    /// Seconds each frame shows (of the first frame; tcod writes one delay for all).
    pub frame_seconds: f64,
    /// How often it plays; 0 = forever.
    pub plays: u32,
}

/// Reads an animated PNG written by [`AnimatedPng`] (8-bit RGB, full-size frames).
pub fn read_animated_png(path: &Path) -> Result<Animation, PictureError> {
    let file = File::open(path).map_err(io_error(path))?;
    let decode = |source| PictureError::Decode {
        path: path.to_path_buf(),
        source,
    };
    let mut reader = png::Decoder::new(BufReader::new(file))
        .read_info()
        .map_err(decode)?;
    let info = reader.info();
    let control = info
        .animation_control
        .ok_or_else(|| PictureError::NotAnimated(path.to_path_buf()))?;
    let (width, height) = (info.width as usize, info.height as usize);
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
        return Err(PictureError::Format {
            path: path.to_path_buf(),
            what: format!(
                "{:?} {:?} frames, expected 8-bit RGB",
                info.color_type, info.bit_depth
            ),
        });
    }
    // The count comes from the file: reserve little up front, frames grow as they decode.
    let mut frames = Vec::with_capacity((control.num_frames as usize).min(256));
    let mut frame_seconds = 0.0;
    let mut buffer = vec![0u8; reader.output_buffer_size().unwrap_or(width * height * 3)];
    for index in 0..control.num_frames as usize {
        let output = reader.next_frame(&mut buffer).map_err(decode)?;
        let found = (output.width as usize, output.height as usize);
        if found != (width, height) {
            return Err(PictureError::FrameSize {
                path: path.to_path_buf(),
                frame: index,
                expected: (width, height),
                found,
            });
        }
        if let Some(fc) = reader.info().frame_control {
            if index == 0 {
                let den = if fc.delay_den == 0 { 100 } else { fc.delay_den };
                frame_seconds = fc.delay_num as f64 / den as f64;
            }
        }
        let data = buffer[..width * height * 3].to_vec();
        frames.push(Image::from_vec(width, height, 3, data).expect("the frame's own size"));
    }
    Ok(Animation {
        frames,
        frame_seconds,
        plays: control.num_plays,
    })
}

/// The `ffmpeg` executable on PATH, if there is one.
pub fn find_ffmpeg() -> Option<PathBuf> {
    let name = format!("ffmpeg{}", std::env::consts::EXE_SUFFIX);
    std::env::split_paths(&std::env::var_os("PATH")?)
        .map(|dir| dir.join(&name))
        .find(|candidate| candidate.is_file())
}

/// An MP4 being written by an `ffmpeg` child process fed raw RGB frames on its standard
/// input (frames padded to even sizes, as H.264's 4:2:0 needs).
pub struct Mp4Writer {
    path: PathBuf,
    staged: StagedFile,
    child: Child,
    stdin: Option<ChildStdin>,
    size: (usize, usize),
    written: usize,
}

impl Mp4Writer {
    /// Starts `ffmpeg` (from PATH) for frames of `width × height` at `fps`.
    pub fn spawn(path: &Path, width: usize, height: usize, fps: f32) -> Result<Self, PictureError> {
        let ffmpeg = find_ffmpeg().ok_or_else(|| PictureError::Ffmpeg {
            path: path.to_path_buf(),
            status: "not found".into(),
            stderr: "no ffmpeg on PATH; write an animated PNG (.png) instead".into(),
        })?;
        let staged = StagedFile::new(path);
        let mut child = Command::new(ffmpeg)
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
            ])
            .arg("-s")
            .arg(format!("{width}x{height}"))
            .arg("-r")
            .arg(format!("{fps}"))
            .args(["-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])
            .args(["-pix_fmt", "yuv420p", "-f", "mp4"])
            .arg(staged.path())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(io_error(path))?;
        let stdin = child.stdin.take();
        Ok(Self {
            path: path.to_path_buf(),
            staged,
            child,
            stdin,
            size: (width, height),
            written: 0,
        })
    }

    /// Sends the next frame (RGB, the video's size).
    pub fn push(&mut self, frame: &Image<u8>) -> Result<(), PictureError> {
        if frame.size() != self.size || frame.channels() != 3 {
            return Err(PictureError::FrameSize {
                path: self.path.clone(),
                frame: self.written,
                expected: self.size,
                found: frame.size(),
            });
        }
        let stdin = self.stdin.as_mut().expect("open until finish");
        if stdin.write_all(frame.data()).is_err() {
            // ffmpeg stopped; its own message says why.
            return Err(self.failure());
        }
        self.written += 1;
        Ok(())
    }

    fn failure(&mut self) -> PictureError {
        drop(self.stdin.take());
        let status = self
            .child
            .wait()
            .map_or_else(|e| e.to_string(), |s| s.to_string());
        let mut stderr = String::new();
        if let Some(mut pipe) = self.child.stderr.take() {
            let _ = pipe.read_to_string(&mut stderr);
        }
        let _ = std::fs::remove_file(self.staged.path());
        PictureError::Ffmpeg {
            path: self.path.clone(),
            status,
            stderr: stderr.trim().to_string(),
        }
    }

    /// Closes the stream, waits for `ffmpeg` and gives the file its name.
    pub fn finish(mut self) -> Result<PathBuf, PictureError> {
        drop(self.stdin.take());
        let status = self.child.wait().map_err(io_error(&self.path))?;
        if !status.success() || self.written == 0 {
            return Err(self.failure());
        }
        self.staged
            .commit()
            .map_err(|(path, source)| PictureError::Io { path, source })?;
        Ok(self.path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files_in(dir: &Path) -> usize {
        std::fs::read_dir(dir).unwrap().count()
    }

    fn frame(t: usize) -> Image<u8> {
        Image::from_fn(9, 5, 3, |x, y, c| (x * 20 + y * 7 + c * 3 + t * 31) as u8)
    }

    #[test]
    fn an_animated_png_reads_back_frame_for_frame() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        let mut animation = AnimatedPng::create(&path, 9, 5, 3, 10.0).unwrap();
        for t in 0..3 {
            animation.push(&frame(t)).unwrap();
        }
        assert!(!path.exists(), "named only when complete");
        assert_eq!(animation.finish().unwrap(), path);
        let back = read_animated_png(&path).unwrap();
        assert_eq!(back.frames.len(), 3);
        for (t, f) in back.frames.iter().enumerate() {
            assert_eq!(f, &frame(t), "frame {t}");
        }
        assert!((back.frame_seconds - 0.1).abs() < 1e-9);
        assert_eq!(back.plays, 0);
        assert_eq!(files_in(dir.path()), 1, "no temporary file left");
    }

    #[test]
    fn wrong_sizes_and_missing_frames_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.png");
        let mut animation = AnimatedPng::create(&path, 9, 5, 2, 10.0).unwrap();
        let wrong = Image::filled(8, 5, 3, 0u8);
        assert!(matches!(
            animation.push(&wrong),
            Err(PictureError::FrameSize { frame: 0, .. })
        ));
        animation.push(&frame(0)).unwrap();
        let error = animation.finish().unwrap_err();
        assert!(
            matches!(
                error,
                PictureError::MissingFrames {
                    written: 1,
                    announced: 2,
                    ..
                }
            ),
            "{error}"
        );
        assert!(!path.exists() && files_in(dir.path()) == 0);
        assert!(matches!(
            AnimatedPng::create(&path, 9, 5, 0, 10.0),
            Err(PictureError::BadSettings { .. })
        ));
        // A still PNG is not an animation.
        tcod_data::formats::rgb::write_rgb8(&path, &frame(0)).unwrap();
        assert!(matches!(
            read_animated_png(&path),
            Err(PictureError::NotAnimated(_))
        ));
    }

    #[test]
    fn an_mp4_is_written_when_ffmpeg_is_on_path() {
        if find_ffmpeg().is_none() {
            eprintln!("skipped: no ffmpeg on PATH");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.mp4");
        let mut video = Mp4Writer::spawn(&path, 9, 5, 10.0).unwrap();
        for t in 0..4 {
            video.push(&frame(t)).unwrap();
        }
        video.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[4..8], b"ftyp", "an MP4 container");
    }
}
