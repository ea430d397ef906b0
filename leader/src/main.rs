//! `leader --graph FILE`: the leader (agent 0) as its own process. It flies its input
//! profile from its own state and tells its children `x_0` and `gamma`.

use std::process::ExitCode;

use clap::Parser;
use leader::member::LeaderMember;
use swarm_shell::member::{member_main, MemberArgs};
use topology::process::{self, Sigpipe};
use wire::member::Controller;

#[derive(Parser)]
#[command(version, about = "The leader of a formation swarm, as its own process")]
struct Cli {
    #[command(flatten)]
    member: MemberArgs,
}

fn main() -> ExitCode {
    // member_main reports its own failures (and logs them): the body cannot fail
    process::main("leader", Sigpipe::Quiet, || {
        let cli = Cli::parse();
        Ok::<_, std::convert::Infallible>(member_main(
            "leader",
            &cli.member,
            |_| Ok(0),
            |swarm, _| {
                Ok(topology::with_dims!(swarm.model, swarm.dim, |D, N| {
                    Box::new(LeaderMember::<D, N>::new(swarm)) as Box<dyn Controller>
                }))
            },
        ))
    })
}
