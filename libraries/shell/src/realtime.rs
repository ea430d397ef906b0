//! What a process that keeps the swarm's clock asks of the kernel. Every plant process
//! (`plant-sim run`, `vehicle-plant`) asks the same, through `plant_sim::shell`: a real-time
//! plant starts tick k at `t0 + k dt` however busy the agents keep the cores
//! (docs/architecture.md "Real time").

/// In real time the plant is the clock: its ticks must start on time however busy the
/// agents keep the cores. It asks for precise timer wake-ups (1 us of slack instead of
/// the default 50 us) and, where allowed (root, or CAP_SYS_NICE), a higher scheduling
/// priority than the agents; elsewhere it runs on at the default, and says so.
pub fn clock_first() {
    // SAFETY: prctl and setpriority only change this process's scheduling parameters.
    unsafe {
        if libc::setpriority(libc::PRIO_PROCESS, 0, -10) != 0 {
            tracing::info!(
                "running at the default priority (raising it needs root or CAP_SYS_NICE)"
            );
        }
        // last: what shows in /proc/<pid>/timerslack_ns once every ask is made
        libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong, 0, 0, 0);
    }
}

/// Each port costs a few file descriptors and the plant has two per agent: lift the soft
/// limit to the hard one so that 128 agents fit.
pub fn raise_fd_limit() {
    // SAFETY: getrlimit/setrlimit only read and write the struct we pass.
    unsafe {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) == 0 && lim.rlim_cur < lim.rlim_max {
            lim.rlim_cur = lim.rlim_max;
            libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
        }
    }
}
