//! `omomo synth CAPTURE --mesh MESH [--offset OFFSET.json] -o out.{glb,json,bvh,npz}`:
//! the whole pipeline offline, with a progress line, for people who do not
//! need the server.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use burn::prelude::Device;
use capture_format::poselog::CameraAxes;
use capture_format::{CaptureOptions, InputFiles, UpAxis, ZipLimits, load_capture};
use motion_format::HumanMotion;
use omomo::bundle::ModelBundle;
use omomo::contact::ContactMode;
use omomo::pipeline::{Progress, SynthesisOptions, synthesize};
use omomo::sampler::SamplerKind;

/// Flags of `omomo synth`.
#[derive(clap::Args)]
pub struct Args {
    /// Pose log: a file, an export folder or a zip.
    pub capture: PathBuf,
    /// The object's mesh (OBJ, PLY, GLB/glTF).
    #[arg(long)]
    pub mesh: PathBuf,
    /// Rig offset JSON (`T_obj_cam`).
    #[arg(long)]
    pub offset: Option<PathBuf>,
    /// The mesh file's up axis: `auto` (default; glTF is y by its spec,
    /// OBJ/PLY are judged at rest), `y` or `z`.
    #[arg(long, default_value = "auto")]
    pub mesh_up: String,
    /// Read the pose log's rotations in these camera axes (`gl` or `cv`)
    /// instead of what its format documents or its data suggest.
    #[arg(long)]
    pub camera_axes: Option<String>,
    /// Output file; the extension picks the format (glb, json, jsonl, bvh, npz).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Model bundle directory (default: the shipped `models/default`).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// `ddim` (default, fast) or `ddpm` (the reference 1000-step sampler).
    #[arg(long, default_value = "ddim")]
    pub sampler: String,
    /// DDIM steps (ignored for ddpm); default from the model bundle.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Number of samples; more than one writes `NAME.sampleK.EXT`.
    #[arg(long, default_value_t = 1)]
    pub samples: usize,
    /// Random seed (same seed, same motion).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Contact constraints: `hysteresis` (default), `reference` or `off`.
    #[arg(long, default_value = "hysteresis")]
    pub contact: String,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let format = OutputFormat::from_path(&args.output)?;
    let model_dir = args
        .model
        .clone()
        .unwrap_or_else(|| super::default_model_dir(Path::new("models/default")));
    let device = Device::flex();
    let bundle = ModelBundle::load(&model_dir, &device)
        .with_context(|| format!("loading model bundle {}", model_dir.display()))?;
    let input = InputFiles::from_path(&args.capture, &ZipLimits::default())
        .with_context(|| format!("reading {}", args.capture.display()))?;
    let mesh_bytes = read(&args.mesh)?;
    let offset = args.offset.as_deref().map(read).transpose()?;
    let mut capture_options = CaptureOptions::default();
    capture_options.mesh.up_axis =
        UpAxis::from_option_name(&args.mesh_up).map_err(anyhow::Error::msg)?;
    capture_options.camera_axes = args
        .camera_axes
        .as_deref()
        .map(CameraAxes::from_name)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let capture = load_capture(
        &input,
        &file_name(&args.mesh),
        &mesh_bytes,
        offset.as_deref(),
        &capture_options,
    )?;
    for warning in &capture.report.warnings {
        eprintln!("warning: {warning}");
    }
    let options = SynthesisOptions {
        sampler: match args.sampler.as_str() {
            "ddpm" => SamplerKind::Ddpm,
            "ddim" => SamplerKind::Ddim {
                steps: match (args.steps, bundle.sampler.kind) {
                    (Some(steps), _) => steps,
                    (None, SamplerKind::Ddim { steps }) => steps,
                    (None, SamplerKind::Ddpm) => 50,
                },
            },
            other => anyhow::bail!("unknown sampler `{other}`: use ddim or ddpm"),
        },
        samples: args.samples,
        seed: args.seed,
        contact_mode: match args.contact.as_str() {
            "hysteresis" => ContactMode::default(),
            "reference" => ContactMode::Reference,
            "off" => ContactMode::Off,
            other => {
                anyhow::bail!("unknown contact mode `{other}`: use hysteresis, reference or off")
            }
        },
        segment: None,
        stage1_candidates: bundle.sampler.stage1_candidates,
        stage1_pick: bundle.sampler.stage1_pick,
    };
    let cancel = AtomicBool::new(false);
    let mut bar = ProgressBar::new();
    let mut show = |p: Progress| bar.update(&server::synthesis::run_progress(&p));
    let started = std::time::Instant::now();
    let motions = synthesize(
        &bundle,
        &device,
        &capture.track,
        &capture.mesh,
        &options,
        &mut show,
        &cancel,
    )?;
    bar.finish();
    eprintln!(
        "synthesized {} sample(s) of {} frames in {:.1} s",
        motions.len(),
        motions.first().map_or(0, HumanMotion::frame_count),
        started.elapsed().as_secs_f64()
    );
    for (index, motion) in motions.iter().enumerate() {
        let path = sample_path(&args.output, index, motions.len());
        write_motion(motion, format, &path)?;
        eprintln!("wrote {} ({} frames)", path.display(), motion.frame_count());
    }
    Ok(())
}

/// One status line on stderr: redrawn in place on a terminal, a line per
/// window (and stage change) when stderr is a file or pipe.
struct ProgressBar {
    terminal: bool,
    last: Option<(u32, &'static str, u32)>,
}

impl ProgressBar {
    const WIDTH: usize = 30;

    fn new() -> Self {
        Self {
            terminal: std::io::stderr().is_terminal(),
            last: None,
        }
    }

    fn update(&mut self, p: &server::jobs::runner::RunProgress) {
        let percent = (p.fraction * 100.0).floor() as u32;
        let key = if self.terminal {
            (percent, p.stage, p.step)
        } else {
            (p.window, p.stage, 0)
        };
        if self.last == Some(key) {
            return;
        }
        self.last = Some(key);
        let filled = (p.fraction * Self::WIDTH as f64).round() as usize;
        let line = format!(
            "[{}{}] {percent:>3}%  window {}/{}  {} step {}/{}",
            "#".repeat(filled.min(Self::WIDTH)),
            " ".repeat(Self::WIDTH - filled.min(Self::WIDTH)),
            p.window + 1,
            p.windows,
            p.stage,
            p.step,
            p.steps
        );
        if self.terminal {
            eprint!("\r{line:<72}");
        } else {
            eprintln!("{line}");
        }
    }

    fn finish(&self) {
        let line = format!("[{}] 100%  done", "#".repeat(Self::WIDTH));
        if self.terminal {
            eprintln!("\r{line:<72}");
        } else {
            eprintln!("{line}");
        }
    }
}

/// Output formats, picked by file extension.
#[derive(Debug, Clone, Copy)]
enum OutputFormat {
    Glb,
    Json,
    JsonLines,
    Bvh,
    Npz,
}

impl OutputFormat {
    fn from_path(path: &Path) -> anyhow::Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        Ok(match ext.as_str() {
            "glb" => Self::Glb,
            "json" => Self::Json,
            "jsonl" => Self::JsonLines,
            "bvh" => Self::Bvh,
            "npz" => Self::Npz,
            _ => anyhow::bail!(
                "cannot tell the output format from `{}`: use .glb, .json, .jsonl, .bvh or .npz",
                path.display()
            ),
        })
    }
}

fn write_motion(motion: &HumanMotion, format: OutputFormat, path: &Path) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut out = std::io::BufWriter::new(file);
    match format {
        OutputFormat::Glb => motion_format::write_glb(motion, &mut out)?,
        OutputFormat::Json => motion_format::write_json(motion, &mut out)?,
        OutputFormat::JsonLines => motion_format::write_jsonl(motion, &mut out)?,
        OutputFormat::Bvh => motion_format::write_bvh(motion, &mut out)?,
        OutputFormat::Npz => motion_format::write_npz(motion, &mut out)?,
    }
    out.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn sample_path(output: &Path, index: usize, count: usize) -> PathBuf {
    if count <= 1 {
        return output.to_path_buf();
    }
    let stem = output
        .file_stem()
        .map(|s| s.to_string_lossy())
        .unwrap_or_default();
    let ext = output
        .extension()
        .map(|s| s.to_string_lossy())
        .unwrap_or_default();
    output.with_file_name(format!("{stem}.sample{index}.{ext}"))
}

fn read(path: &Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}
