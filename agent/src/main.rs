//! `agent --graph FILE --id I`: one follower as its own process. It takes from the graph
//! file only what follower I may know (its own spec, its in-neighbours, epsilon, mu2) and
//! hears every other agent only through its link.

use std::process::ExitCode;

use agent::member::FollowerMember;
use clap::Parser;
use swarm_shell::member::{member_main, MemberArgs};
use topology::process::{self, Sigpipe};
use wire::member::Controller;

#[derive(Parser)]
#[command(version, about = "A follower of a formation swarm, as its own process")]
struct Cli {
    #[command(flatten)]
    member: MemberArgs,
    /// this follower's id (1 to N)
    #[arg(long)]
    id: usize,
}

fn main() -> ExitCode {
    // member_main reports its own failures (and logs them): the body cannot fail
    process::main("agent", Sigpipe::Quiet, || {
        let cli = Cli::parse();
        let id = cli.id;
        Ok::<_, std::convert::Infallible>(member_main(
            &format!("agent --id {id}"),
            &cli.member,
            |swarm| {
                swarm.follower(id).map(|f| f.id).ok_or_else(|| {
                    format!(
                        "{} has no follower {id}: its followers are 1 to {}; start the agent with one of those ids",
                        swarm.path.display(),
                        swarm.n()
                    )
                })
            },
            |swarm, id| {
                let p = topology::analysis::riccati_p(swarm, swarm.epsilon)
                    .map_err(|e| e.to_string())?;
                Ok(topology::with_dims!(swarm.model, swarm.dim, |D, N| {
                    Box::new(FollowerMember::<D, N>::new(swarm, id, &p)) as Box<dyn Controller>
                }))
            },
        ))
    })
}
