//! `leader --graph FILE`: the leader (agent 0) as its own process. It flies its input
//! profile from its own state and tells its children `x_0` and `gamma`.

use std::process::ExitCode;

use clap::Parser;
use leader::member::LeaderMember;
use link_iceoryx2::shell::{abort_on_panic, member_main, quiet_sigpipe, MemberArgs};
use wire::member::Controller;

#[derive(Parser)]
#[command(version, about = "The leader of a formation swarm, as its own process")]
struct Cli {
    #[command(flatten)]
    member: MemberArgs,
}

fn main() -> ExitCode {
    abort_on_panic();
    quiet_sigpipe();
    let cli = Cli::parse();
    member_main(
        "leader",
        &cli.member,
        |_| Ok(0),
        |swarm, _| {
            Ok(topology::with_dims!(swarm.model, swarm.dim, |D, N| {
                Box::new(LeaderMember::<D, N>::new(swarm)) as Box<dyn Controller>
            }))
        },
    )
}
