//! `uavdiag graph`: the association graph, and optionally the network's
//! shapes, costs and timings.

use crate::graph::AssociationGraph;
use crate::model::{info, ModelConfig, TemporalPadding};

/// `uavdiag graph`: print the association graph (and optionally the network).
#[derive(Debug, clap::Args)]
pub struct GraphArgs {
    /// Show the STDGCN-non-A graph (self-loops only).
    #[arg(long)]
    pub self_loops_only: bool,
    /// Also print the network: Table 3 stage shapes, parameters, multiply-adds.
    #[arg(long)]
    pub model: bool,
    /// Temporal padding of the network shown by --model: same (the paper) or valid.
    #[arg(long, default_value = "same", value_parser = ["same", "valid"])]
    pub padding: String,
    /// Time this many batch-1 forwards, median per stage (random weights, eval mode; implies --model).
    #[arg(long, value_name = "N")]
    pub time: Option<usize>,
}

pub fn run_cli(args: GraphArgs) -> anyhow::Result<()> {
    let graph = AssociationGraph::for_model(!args.self_loops_only);
    print!("{}", graph.report());
    if args.model || args.time.is_some() {
        let mut cfg = ModelConfig {
            use_graph: !args.self_loops_only,
            ..Default::default()
        };
        if args.padding == "valid" {
            cfg.temporal_padding = TemporalPadding::Valid;
        }
        println!();
        print!("{}", info::report(&cfg)?);
        if let Some(n) = args.time {
            print!("{}", info::time_forward(&cfg, n)?);
        }
    }
    Ok(())
}
