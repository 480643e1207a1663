//! The paper's evaluation (§4.4, docs/method.md §5): temporal metrics (OPW, SC, RTC, TCC, TCM), spatial
//! metrics (RAE, RMS, RMS(log), δ1–3, SD(L1)), Video Depth Anything's TAE, their masks, SSIM,
//! per-frame alignment of monocular predictions, a classical dense optical flow, sequence-level
//! reports and EPI pictures.

pub mod align;
pub mod epi;
pub mod evaluate;
pub mod frames;
pub mod masks;
pub mod optical_flow;
pub mod source;
pub mod spatial;
pub mod ssim;
pub mod table;
pub mod tae;
pub mod temporal;
