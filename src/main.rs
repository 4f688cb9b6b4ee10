//! The `semmap` command line.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use oxigraph::model::NamedNode;
use oxigraph::store::Store;

use semmap::ontology::{Ontology, format_from_name};
use semmap::semantics::{ClassId, ClassRelations, HopDecay, LikelihoodModel, Likelihoods, PaperTable};

#[derive(Parser)]
#[command(name = "semmap", version, about = "Semantic topological localization and mapping")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Work with ontology files.
    Ontology {
        #[command(subcommand)]
        command: OntologyCommand,
    },
    /// Run the paper's simulation (Table 1) or your own worlds.
    Simulate(semmap::sim::cli::SimulateArgs),
}

#[derive(Clone, Copy, ValueEnum)]
enum Model {
    /// The paper's table: same 1.0, parent/child 0.5, sibling 0.25, else 0.05.
    Paper,
    /// Graded by hops: 0.5^hops for ancestors/descendants, floor 0.05.
    HopDecay,
}

#[derive(Subcommand)]
enum OntologyCommand {
    /// Load and validate an ontology; report classes, depth, labels, warnings.
    Check {
        /// Ontology file (.ttl, .rdf/.owl, .nt, .jsonld).
        file: PathBuf,
        /// Format, if not given by the file name (turtle, rdfxml, ntriples, jsonld).
        #[arg(long)]
        format: Option<String>,
    },
    /// The relation and likelihood between two labels or class IRIs.
    Relate {
        /// Ontology file.
        file: PathBuf,
        /// First label or IRI (the observed one).
        a: String,
        /// Second label or IRI (the one seen at the place).
        b: String,
        /// Format, if not given by the file name.
        #[arg(long)]
        format: Option<String>,
        /// Preferred language for labels.
        #[arg(long, default_value = "en")]
        lang: String,
        /// Likelihood model.
        #[arg(long, value_enum, default_value_t = Model::Paper)]
        model: Model,
    },
}

fn load(file: &std::path::Path, format: Option<&str>) -> anyhow::Result<(Ontology, f64)> {
    let store = Store::new()?;
    let format = format.map(format_from_name).transpose()?;
    let graph = NamedNode::new("urn:semmap:ontology:cli")?;
    let started = Instant::now();
    let ontology =
        Ontology::load_file(&store, graph, file, format).with_context(|| format!("loading {}", file.display()))?;
    Ok((ontology, started.elapsed().as_secs_f64()))
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Simulate(args) => semmap::sim::cli::run(args)?,
        Command::Ontology { command: OntologyCommand::Check { file, format } } => {
            let (o, secs) = load(&file, format.as_deref())?;
            let n = o.class_count();
            let t = o.relations();
            let roots: Vec<&str> =
                (0..n).map(|i| ClassId(i as u32)).filter(|&c| t.is_root(c)).map(|c| o.class_iri(c)).collect();
            let multi: Vec<&str> =
                (0..n).map(|i| ClassId(i as u32)).filter(|&c| t.parents(c).len() > 1).map(|c| o.class_iri(c)).collect();
            let equivalent: Vec<String> =
                o.classes().iter().filter(|c| c.iris.len() > 1).map(|c| c.iris.join(" = ")).collect();
            println!("file:        {}", file.display());
            println!("ontology:    {}", o.iri().unwrap_or("(no owl:Ontology)"));
            println!("version:     {}", o.version().unwrap_or("(no owl:versionInfo)"));
            println!("triples:     {}", o.triple_count());
            println!("classes:     {n}");
            println!("labels:      {} distinct (normalised)", o.labels().len());
            println!("max depth:   {}", o.max_depth());
            println!("roots:       {}", roots.join(", "));
            println!("multiple inheritance: {}", if multi.is_empty() { "none".to_string() } else { multi.join(", ") });
            println!(
                "equivalent classes:   {}",
                if equivalent.is_empty() { "none".to_string() } else { equivalent.join("; ") }
            );
            println!("cycles:      none");
            println!("warnings:    {}", o.warnings().len());
            for w in o.warnings() {
                println!("  warning: {w}");
            }
            println!("load time:   {:.1} ms", secs * 1e3);
        }
        Command::Ontology { command: OntologyCommand::Relate { file, a, b, format, lang, model } } => {
            let (o, _) = load(&file, format.as_deref())?;
            let ca = o.resolve_one(&a, Some(&lang))?;
            let cb = o.resolve_one(&b, Some(&lang))?;
            let relation = o.relate(ca, cb);
            let model = match model {
                Model::Paper => Likelihoods::Paper(PaperTable::default()),
                Model::HopDecay => Likelihoods::HopDecay(HopDecay::default()),
            };
            println!("{a:?} -> {} ({})", o.class_iri(ca), o.display_label(ca, Some(&lang)));
            println!("{b:?} -> {} ({})", o.class_iri(cb), o.display_label(cb, Some(&lang)));
            println!(
                "relation:   {} is {} of {}",
                o.display_label(ca, Some(&lang)),
                relation,
                o.display_label(cb, Some(&lang))
            );
            println!("likelihood: {}", model.likelihood(relation));
        }
    }
    Ok(())
}
