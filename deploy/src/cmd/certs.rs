//! `unidex certs`: the credentials of a deployment. One certificate authority, and a key and
//! certificate for each role, signed by it. The router admits only peers whose certificate
//! the CA signed (mutual TLS), and its access control (`deploy/tls/router.json5`) gives each
//! role, named by its certificate's common name, only the keys that role uses.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use unidex_common::atomic_file::write_atomically;

/// The roles that get a certificate, by common name (what the router's access control names).
pub const ROLES: [&str; 4] = ["router", "learner", "actor", "observer"];

/// `unidex certs` arguments.
#[derive(Args, Debug)]
pub struct CertsArgs {
    /// The folder to write `ca.pem`, `ca.key` and `<role>.pem`, `<role>.key` for each of
    /// router, learner, actor, observer (created if needed).
    #[arg(long)]
    out: PathBuf,
    /// A name or address the router is reached by (repeat for several): the roles check the
    /// router's certificate against it.
    #[arg(long = "host", required = true)]
    hosts: Vec<String>,
    /// Replace credentials already in `--out` (otherwise refused, so a deployment's CA is
    /// never lost by accident).
    #[arg(long)]
    force: bool,
    /// Print the files written as JSON.
    #[arg(long)]
    json: bool,
}

/// Writes a fresh CA and one certificate per role.
pub fn run(args: &CertsArgs) -> anyhow::Result<()> {
    // Any of the files: `ca.key` is meant to be moved off the cluster, so its absence says
    // nothing.
    let names = ["ca.pem".to_owned(), "ca.key".to_owned()]
        .into_iter()
        .chain(ROLES.iter().flat_map(|r| [format!("{r}.pem"), format!("{r}.key")]));
    if let Some(found) = names.map(|n| args.out.join(n)).find(|p| p.exists())
        && !args.force
    {
        anyhow::bail!(
            "{}: credentials exist already (--force replaces them, and every role then needs the new ones)",
            found.display()
        );
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let ca_key = KeyPair::generate()?;
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.distinguished_name.push(DnType::CommonName, "unidex deployment CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    let ca_cert = ca.self_signed(&ca_key)?;
    let mut written = vec![
        write(&args.out, "ca.pem", &ca_cert.pem(), false)?,
        write(&args.out, "ca.key", &ca_key.serialize_pem(), true)?,
    ];
    let issuer = Issuer::new(ca, ca_key);
    for role in ROLES {
        // The router's certificate names the hosts it is reached by; the others are clients.
        let names = if role == "router" { args.hosts.clone() } else { Vec::new() };
        let mut p = CertificateParams::new(names)?;
        p.distinguished_name.push(DnType::CommonName, role);
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
        p.extended_key_usages =
            vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let key = KeyPair::generate()?;
        let cert = p.signed_by(&key, &issuer)?;
        written.push(write(&args.out, &format!("{role}.pem"), &cert.pem(), false)?);
        written.push(write(&args.out, &format!("{role}.key"), &key.serialize_pem(), true)?);
    }
    if args.json {
        println!("{}", serde_json::json!({ "out": args.out, "files": written, "router_hosts": args.hosts }));
    } else {
        eprintln!(
            "wrote {} files to {}: give each host ca.pem and its role's .pem and .key; keep ca.key off the cluster",
            written.len(),
            args.out.display()
        );
    }
    Ok(())
}

/// Writes one PEM file; its path.
fn write(dir: &Path, name: &str, pem: &str, secret: bool) -> anyhow::Result<PathBuf> {
    let path = dir.join(name);
    let written =
        if secret { create_secret(&path, pem.as_bytes()) } else { write_atomically(&path, pem.as_bytes()) };
    written.with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// A key file, created readable by its owner only (never wider, not even for a moment).
#[cfg(unix)]
fn create_secret(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new().write(true).create(true).truncate(true).mode(0o600).open(path)?;
    // `mode` applies only to a new file: one replaced under --force is narrowed too.
    f.set_permissions(std::os::unix::fs::PermissionsExt::from_mode(0o600))?;
    f.write_all(bytes)
}

#[cfg(not(unix))]
fn create_secret(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomically(path, bytes)
}
