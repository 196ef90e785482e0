//! The cluster's hosts: one network namespace each, all on one bridge that lives in a
//! namespace of its own, so nothing is added to the machine's own network stack.

use std::process::Command;

use anyhow::{Context, bail};

/// Every namespace this harness makes starts with this; leftovers of a harness that was
/// killed are found (and removed) by it.
pub const PREFIX: &str = "uxc-";

/// The hosts' subnet: `10.213.0.0/24`, a private range used only inside the namespaces.
const SUBNET: &str = "10.213.0";

/// One host: a namespace, its address and its one interface (`eth0`).
#[derive(Clone, Debug)]
pub struct Host {
    /// The host's name (`router`, `learner`, `actor1`, …).
    pub name: String,
    /// Its network namespace.
    pub ns: String,
    /// Its IPv4 address.
    pub addr: String,
}

/// The namespaces and links of one scenario; dropping it removes them all.
pub struct Cluster {
    hosts: Vec<Host>,
    switch: String,
}

impl Cluster {
    /// Makes a host for each of `names` (addresses `.1`, `.2`, … in order) on one bridge.
    pub fn create(names: &[&str]) -> anyhow::Result<Self> {
        let switch = format!("{PREFIX}switch");
        let mut cluster = Self { hosts: Vec::new(), switch: switch.clone() };
        ip(&["netns", "add", &switch])?;
        ip(&["-n", &switch, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &switch, "link", "set", "br0", "up"])?;
        for (k, name) in names.iter().enumerate() {
            let host = Host {
                name: (*name).to_owned(),
                ns: format!("{PREFIX}{name}"),
                addr: format!("{SUBNET}.{}", k + 1),
            };
            ip(&["netns", "add", &host.ns])?;
            // Pushed before the links: a failure below still tears this namespace down.
            cluster.hosts.push(host.clone());
            let port = format!("p-{name}");
            ip(&[
                "link", "add", "eth0", "netns", &host.ns, "type", "veth", "peer", "name", &port, "netns",
                &switch,
            ])?;
            ip(&["-n", &switch, "link", "set", &port, "master", "br0", "up"])?;
            ip(&["-n", &host.ns, "addr", "add", &format!("{}/24", host.addr), "dev", "eth0"])?;
            ip(&["-n", &host.ns, "link", "set", "eth0", "up"])?;
            ip(&["-n", &host.ns, "link", "set", "lo", "up"])?;
        }
        Ok(cluster)
    }

    /// The host called `name`.
    pub fn host(&self, name: &str) -> &Host {
        self.hosts.iter().find(|h| h.name == name).unwrap_or_else(|| panic!("no host {name}"))
    }

    /// Brings `host`'s link down or up.
    pub fn set_link(&self, host: &str, up: bool) -> anyhow::Result<()> {
        ip(&["-n", &self.host(host).ns, "link", "set", "eth0", if up { "up" } else { "down" }])
    }

    /// Makes `host`'s outgoing link lossy and slow: `tc netem loss 10% delay 100ms` where the
    /// kernel has netem; where it does not (`CONFIG_NET_SCH_NETEM` off, as on some VM kernels),
    /// a 2 Mbit/s `tbf` link, and 10 % loss from an nftables rule where `nft` is installed.
    /// Returns what was put on the link.
    pub fn impair(&self, host: &str) -> anyhow::Result<String> {
        let ns = self.host(host).ns.as_str();
        let tc = |spec: &[&str]| {
            let mut args = vec!["netns", "exec", ns, "tc", "qdisc", "add", "dev", "eth0", "root"];
            args.extend(spec);
            ip(&args)
        };
        match tc(&["netem", "loss", "10%", "delay", "100ms"]) {
            Ok(()) => return Ok("netem loss 10% delay 100ms".into()),
            Err(e) if e.to_string().contains("unknown") => {}
            Err(e) => return Err(e),
        }
        tc(&["tbf", "rate", "2mbit", "burst", "32kbit", "latency", "400ms"])?;
        let mut done = "tbf rate 2mbit (this kernel has no netem, so no delay)".to_owned();
        let nft = |rule: &str| ip(&["netns", "exec", ns, "nft", rule]);
        let table = "add table inet unidex_loss";
        let chain = "add chain inet unidex_loss out { type filter hook output priority 0; }";
        let loss = "add rule inet unidex_loss out numgen random mod 100 < 10 drop";
        match nft(table).and_then(|()| nft(chain)).and_then(|()| nft(loss)) {
            Ok(()) => done.push_str(", nftables loss 10%"),
            Err(e) => {
                tracing::warn!("no packet loss: {e:#}");
                done.push_str(", no loss (nft missing)");
            }
        }
        Ok(done)
    }

    /// Takes off what [`Cluster::impair`] put on `host`'s link.
    pub fn repair(&self, host: &str) -> anyhow::Result<()> {
        let ns = self.host(host).ns.as_str();
        ip(&["netns", "exec", ns, "tc", "qdisc", "del", "dev", "eth0", "root"])?;
        // Absent where nft was missing or netem was used.
        let _ = ip(&["netns", "exec", ns, "nft", "delete table inet unidex_loss"]);
        Ok(())
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of each veth, and so the whole link.
        for ns in self.hosts.iter().map(|h| h.ns.as_str()).chain([self.switch.as_str()]) {
            if let Err(e) = ip(&["netns", "del", ns]) {
                tracing::warn!("tearing down {ns}: {e:#}");
            }
        }
    }
}

/// Removes namespaces a killed harness left behind (the caller holds the harness lock, so no
/// other harness owns them).
pub fn remove_leftovers() -> anyhow::Result<()> {
    let out = Command::new("ip").args(["netns", "list"]).output().context("running `ip netns list`")?;
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Some(ns) = line.split_whitespace().next() else { continue };
        if ns.starts_with(PREFIX) {
            tracing::warn!("removing namespace {ns} left by an earlier run");
            ip(&["netns", "del", ns])?;
        }
    }
    Ok(())
}

/// Runs `ip ARGS`; its stderr is the error.
fn ip(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("ip").args(args).output().context("running `ip` (iproute2)")?;
    if !out.status.success() {
        bail!("`ip {}` failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(())
}
