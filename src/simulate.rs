//! `semmap simulate`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use semmap_core::mapping::{DecisionRule, EngineParams};
use semmap_ontology::Ontology;
use semmap_sim::experiment::{SigmaMode, SimConfig, Variant, run_experiment_with};
use semmap_sim::families::Family;
use semmap_sim::mapper::{InProcess, MapperFactory};
use semmap_sim::remote::RemoteFactory;
use semmap_sim::walk::{Drift, HeadingNoise};
use semmap_sim::world::World;
use semmap_sim::{plot, report, user};

/// Which σ settings the default run maps with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SigmaChoice {
    /// The engine's σ (defaults or `--engine`), whatever the noise.
    Engine,
    /// σ matched to each error level.
    Matched,
    /// Both, as two variants (the default).
    Both,
    /// The engine's parameters, the walker reporting its odometry's
    /// accuracy with every leg (the spread comes from it).
    Reported,
}

/// Arguments of `semmap simulate` (boxed, so the CLI's command enum stays
/// small).
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// The options.
    #[command(flatten)]
    pub options: Box<SimulateOptions>,
}

/// The options of `semmap simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateOptions {
    /// The ontology worlds' features and the user's words come from: a file,
    /// or the name of a bundled ontology (`urban`, `indoor`) when no file
    /// has that name.
    #[arg(long, value_name = "FILE|NAME", default_value = "urban")]
    pub ontology: PathBuf,
    /// Run on these world files (JSON, `semmap-world/1`) instead of the 18
    /// built-in worlds. Repeatable.
    #[arg(long = "world", value_name = "FILE")]
    pub worlds: Vec<PathBuf>,
    /// Write the 18 worlds of `--family` as JSON files into DIR and stop.
    #[arg(long, value_name = "DIR")]
    pub write_worlds: Option<PathBuf>,
    /// The worlds: the 18 built-in ones, or 18 of a held-out family no
    /// setting was tuned on (clustered-lattice, oblique, long-steps,
    /// doubled; see docs/simulation.md).
    #[arg(long, default_value = "built-in", value_parser = family_names(), conflicts_with = "worlds")]
    pub family: String,
    /// Seed of a held-out family's worlds (unused for built-in).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub world_seed: u64,
    /// A JSON configuration: `{"sim": {...}, "variants": [...]}`; flags
    /// below override its `sim` values.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Engine parameters (JSON, `EngineParams`) for the default variants.
    #[arg(long, value_name = "FILE")]
    pub engine: Option<PathBuf>,
    /// Decision threshold τ of the default variants.
    #[arg(long)]
    pub threshold: Option<f64>,
    /// Decision rule of the default variants.
    #[arg(long, value_parser = ["best_place", "existing_mass"])]
    pub rule: Option<String>,
    /// σ settings of the default run.
    #[arg(long, value_enum, default_value_t = SigmaChoice::Both)]
    pub sigma: SigmaChoice,
    /// H, legs of drift the matched σ allows for.
    #[arg(long, default_value_t = 16.0)]
    pub horizon_legs: f64,
    /// Compare engine settings side by side: preset names (default,
    /// matched, existing-mass, tuned, heading, heading-0.5, heading-1, semantic-gate, optimised) or JSON files of a `Variant`
    /// (`{"name": ..., "engine": {...}, "sigma": {...}}`), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub compare: Vec<String>,
    /// Runs (walks) per world.
    #[arg(long)]
    pub runs: Option<usize>,
    /// Master seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Heading error levels e, degrees, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub errors: Option<Vec<f64>>,
    /// Heading error shape: uniform on ±e, or Gaussian with σ = e.
    #[arg(long, value_parser = ["uniform", "gaussian"])]
    pub noise: Option<String>,
    /// When the heading bias moves: every leg, or once per step.
    #[arg(long, value_parser = ["per-leg", "per-step"])]
    pub drift: Option<String>,
    /// Relative path-length error (standard deviation).
    #[arg(long)]
    pub length_sd: Option<f64>,
    /// S = this × N steps.
    #[arg(long)]
    pub steps_per_place: Option<usize>,
    /// Threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write outcome.json, runs.csv, cells.csv and table.txt into DIR.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write SVG figures into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Error level whose maps `--plot` draws.
    #[arg(long, default_value_t = 3.0)]
    pub plot_error: f64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Map through a running semmap server (`http://127.0.0.1:50051`)
    /// instead of the in-process engine: one session per mapped episode.
    #[arg(long, value_name = "URL")]
    pub server: Option<String>,
    /// The server's name for `--ontology` [its file stem]; the server's copy
    /// must be the same file (checked by SHA-256).
    #[arg(long, value_name = "NAME", requires = "server")]
    pub server_ontology: Option<String>,
    /// API token for `--server`.
    #[arg(long, env = "SEMMAP_TOKEN", hide_env_values = true, requires = "server")]
    pub token: Option<String>,
}

fn family_names() -> clap::builder::PossibleValuesParser {
    Family::ALL.map(Family::name).into()
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

fn variants(args: &SimulateOptions, config: &SimConfig) -> anyhow::Result<Vec<Variant>> {
    if !args.compare.is_empty() {
        return args
            .compare
            .iter()
            .map(|spec| match Variant::preset(spec) {
                Some(v) => Ok(v),
                None => read_json::<Variant>(Path::new(spec)).with_context(|| {
                    format!(
                        "--compare {spec:?} is neither a preset ({}) nor a variant file",
                        Variant::PRESETS.join(", ")
                    )
                }),
            })
            .collect();
    }
    if !config.variants.is_empty() {
        return Ok(config.variants.clone());
    }
    let mut engine: EngineParams = match &args.engine {
        Some(p) => read_json(p)?,
        None => EngineParams::default(),
    };
    if let Some(t) = args.threshold {
        engine.threshold = t;
    }
    if let Some(r) = &args.rule {
        engine.rule = if r == "existing_mass" { DecisionRule::ExistingMass } else { DecisionRule::BestPlace };
    }
    let engine_v = Variant { name: "engine-sigma".into(), engine: engine.clone(), sigma: SigmaMode::Engine };
    let matched_v =
        Variant { name: "matched-sigma".into(), engine, sigma: SigmaMode::Matched { horizon_legs: args.horizon_legs } };
    Ok(match args.sigma {
        SigmaChoice::Engine => vec![engine_v],
        SigmaChoice::Matched => vec![matched_v],
        SigmaChoice::Both => vec![engine_v, matched_v],
        SigmaChoice::Reported => {
            vec![Variant { name: "reported-sigma".into(), engine: engine_v.engine, sigma: SigmaMode::Reported }]
        }
    })
}

/// The simulator's ontology from `--ontology`: the file of that name if
/// there is one, else the bundled ontology of that name; with the name a
/// server knows it by (the file's stem, or the bundled name) and its bytes
/// (which the server's copy must equal).
fn simulator_ontology(arg: &Path) -> anyhow::Result<(Ontology, String, String)> {
    if arg.is_file() {
        let bytes = std::fs::read(arg).with_context(|| format!("reading {}", arg.display()))?;
        let format = semmap_ontology::format_from_name(&arg.to_string_lossy())?;
        let ontology = Ontology::read(&bytes, format).with_context(|| format!("loading {}", arg.display()))?;
        let name = arg.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        let hash = semmap_ontology::canonical_hash_of_document(&bytes, format)?;
        return Ok((ontology, name, hash));
    }
    let name = arg.to_string_lossy().to_string();
    let Some(ttl) = semmap_ontology::bundled(&name) else {
        let names: Vec<&str> = semmap_ontology::BUNDLED.iter().map(|(n, _, _)| *n).collect();
        anyhow::bail!("--ontology {name:?}: no such file, and no bundled ontology of that name ({})", names.join(", "));
    };
    let ontology = Ontology::read(ttl.as_bytes(), semmap_ontology::RdfFormat::Turtle)
        .with_context(|| format!("loading the bundled ontology {name}"))?;
    let hash = semmap_ontology::canonical_hash_of_document(ttl.as_bytes(), semmap_ontology::RdfFormat::Turtle)?;
    Ok((ontology, name, hash))
}

/// Run `semmap simulate`: in process, or through the server of `--server`.
pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let args = *args.options;
    let started = Instant::now();
    let (ontology, ontology_name, ontology_hash) = simulator_ontology(&args.ontology)?;
    let features = user::feature_classes(&ontology);

    let family = Family::from_name(&args.family).expect("clap checked the family");
    if let Some(dir) = &args.write_worlds {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for w in family.worlds(&features, args.world_seed)? {
            w.save(&dir.join(format!("{}.json", w.name)))?;
        }
        println!("wrote 18 worlds to {}", dir.display());
        return Ok(());
    }

    let mut config: SimConfig = match &args.config {
        Some(p) => read_json(p)?,
        None => SimConfig::default(),
    };
    let sim = &mut config.sim;
    if let Some(r) = args.runs {
        sim.runs_per_world = r;
    }
    if let Some(s) = args.seed {
        sim.seed = s;
    }
    if let Some(e) = &args.errors {
        sim.error_levels_deg = e.clone();
    }
    if let Some(n) = &args.noise {
        sim.noise.heading = if n == "gaussian" { HeadingNoise::Gaussian } else { HeadingNoise::Uniform };
    }
    if let Some(d) = &args.drift {
        sim.noise.drift = if d == "per-step" { Drift::PerStep } else { Drift::PerLeg };
    }
    if let Some(l) = args.length_sd {
        sim.noise.length_sd = l;
    }
    if let Some(s) = args.steps_per_place {
        sim.steps_per_place = s;
    }
    let variants = variants(&args, &config)?;
    let sim = config.sim.clone();

    let worlds: Vec<World> = if args.worlds.is_empty() {
        family.worlds(&features, args.world_seed)?
    } else {
        args.worlds.iter().map(|p| World::load(p)).collect::<Result<_, _>>()?
    };

    let tasks = (worlds.len() * sim.runs_per_world) as u64;
    let bar = ProgressBar::with_draw_target(Some(tasks), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} walks, ETA {eta}")
            .expect("valid template"),
    );
    let shown = AtomicBool::new(false);
    let t0 = Instant::now();
    // Shown only once the run has taken a second: short runs stay silent.
    let progress = || {
        bar.inc(1);
        if !args.quiet && t0.elapsed() > Duration::from_secs(1) && !shown.swap(true, Ordering::Relaxed) {
            bar.set_draw_target(ProgressDrawTarget::stderr());
        }
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads.unwrap_or(0)).build()?;
    let factory: Box<dyn MapperFactory> = match &args.server {
        None => Box::new(InProcess),
        Some(url) => {
            let name = args.server_ontology.clone().unwrap_or_else(|| ontology_name.clone());
            Box::new(RemoteFactory::connect(url, args.token.as_deref(), &name, &ontology_hash)?)
        }
    };
    let outcome =
        pool.install(|| run_experiment_with(factory.as_ref(), &ontology, &worlds, &variants, &sim, &progress))?;
    bar.finish_and_clear();
    let mapped = t0.elapsed();

    let mut text = String::new();
    for v in &variants {
        text.push_str(&report::table(&outcome, &v.name));
        let bad = report::shape_checks(&outcome, &v.name);
        if bad.is_empty() {
            text.push_str("Paper's shape: holds (semantic < non-semantic everywhere, ratio grows with error, hard ≥ simple at the largest error).\n");
        } else {
            text.push_str("Paper's shape: does not hold:\n");
            for b in bad {
                text.push_str(&format!("  {b}\n"));
            }
        }
        text.push('\n');
    }
    if variants.len() > 1 {
        text.push_str(&report::comparison(&outcome));
    }
    print!("{text}");
    println!(
        "{} worlds × {} runs × {} error levels × {} variants × 2 modes = {} runs mapped in {:.2} s ({} threads); total {:.2} s",
        worlds.len(),
        sim.runs_per_world,
        sim.error_levels_deg.len(),
        variants.len(),
        outcome.runs.len(),
        mapped.as_secs_f64(),
        pool.current_num_threads(),
        started.elapsed().as_secs_f64()
    );

    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        std::fs::write(dir.join("outcome.json"), serde_json::to_string_pretty(&outcome)? + "\n")?;
        std::fs::write(dir.join("runs.csv"), report::runs_csv(&outcome))?;
        std::fs::write(dir.join("cells.csv"), report::cells_csv(&outcome))?;
        std::fs::write(dir.join("table.txt"), &text)?;
        println!("wrote outcome.json, runs.csv, cells.csv, table.txt to {}", dir.display());
    }
    if let Some(dir) = &args.plot {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let mut files = plot::plot_maps(&outcome, &worlds, args.plot_error, dir)?;
        files.push(plot::plot_ratio(&outcome, dir)?);
        for f in files {
            println!("wrote {}", f.display());
        }
    }
    Ok(())
}
