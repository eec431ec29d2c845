//! `host-sim train`: one run of a teacher and a learner in this process.

use super::args::{TrainArgs, run_options};
use super::explain::Explain;
use super::teach::{make_teacher, teach};
use crate::run;

pub(super) fn run(args: &TrainArgs) -> anyhow::Result<()> {
    let opts = run_options(args)?;
    let (mut teacher, web) = make_teacher(args, &opts)?;
    let mut agent = run::LocalAgent::new(&opts).map_err(Explain::explain)?;
    teach(
        args,
        &opts,
        &mut agent,
        teacher.as_mut(),
        web.as_ref(),
        &mut std::io::stdout(),
    )
}
