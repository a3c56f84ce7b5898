//! End-to-end TLS test with the built `sweep` binary: a coordinator serving TLS with a
//! certificate signed by a throw-away CA (generated here with `rcgen`, no network), clients
//! that trust that CA, clients that trust nothing or another CA, and a small sweep submitted,
//! computed and stored over TLS together with the shared token.
//!
//! The sweep check is exact: rows in the Parquet parts == distinct point ids == the grid size,
//! and every stored id is a point of the grid.

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use sweep_grid::Grid;

/// PEM files of one test PKI, all in the test's tempdir.
struct Pki {
    /// The CA that signed the server certificate.
    ca: PathBuf,
    /// A second, unrelated CA (signed nothing the coordinator presents).
    other_ca: PathBuf,
    /// The coordinator's certificate (SANs `localhost` and `127.0.0.1`).
    cert: PathBuf,
    /// The coordinator's private key (PKCS#8).
    key: PathBuf,
}

/// A self-signed CA: its certificate PEM and the issuer that signs with its key.
fn new_ca(name: &str) -> (String, Issuer<'static, KeyPair>) {
    let mut p = CertificateParams::new(Vec::<String>::new()).unwrap();
    p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    p.distinguished_name.push(DnType::CommonName, name);
    p.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let key = KeyPair::generate().unwrap();
    let cert = p.self_signed(&key).unwrap();
    (cert.pem(), Issuer::new(p, key))
}

/// Writes a CA, a server certificate signed by it and a second unrelated CA into `dir`.
///
/// The coordinator prints `https://127.0.0.1:PORT` and clients verify the host of the URL
/// they were given, so the server certificate carries the IP SAN as well as `localhost`.
fn write_pki(dir: &Path) -> Pki {
    let (ca_pem, issuer) = new_ca("sweep test CA");
    let (other_pem, _) = new_ca("sweep unrelated CA");
    let mut p =
        CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()]).unwrap();
    p.distinguished_name
        .push(DnType::CommonName, "sweep coordinator");
    p.key_usages = vec![
        KeyUsagePurpose::DigitalSignature,
        KeyUsagePurpose::KeyEncipherment,
    ];
    p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
    p.use_authority_key_identifier_extension = true;
    let key = KeyPair::generate().unwrap();
    let cert = p.signed_by(&key, &issuer).unwrap();
    let pki = Pki {
        ca: dir.join("ca.pem"),
        other_ca: dir.join("other-ca.pem"),
        cert: dir.join("server.pem"),
        key: dir.join("server.key"),
    };
    std::fs::write(&pki.ca, ca_pem).unwrap();
    std::fs::write(&pki.other_ca, other_pem).unwrap();
    std::fs::write(&pki.cert, cert.pem()).unwrap();
    std::fs::write(&pki.key, key.serialize_pem()).unwrap();
    pki
}

/// `sweep coordinator` on a free loopback port serving TLS with the test PKI's certificate.
fn tls_coordinator(dir: &Path, pki: &Pki, extra: &[&str]) -> (Proc, String) {
    let mut args = vec![
        "--listen",
        "127.0.0.1:0",
        "--tls-cert",
        pki.cert.to_str().unwrap(),
        "--tls-key",
        pki.key.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    coordinator(dir, &args, &[])
}

#[test]
fn tls_coordinator_is_reached_only_through_its_ca() {
    let dir = tempfile::tempdir().unwrap();
    let pki = write_pki(dir.path());
    let (_c, url) = tls_coordinator(dir.path(), &pki, &[]);
    assert!(url.starts_with("https://127.0.0.1:"), "{url}");

    // Trusting the CA that signed the certificate: the call goes through.
    let ca = pki.ca.to_str().unwrap();
    let o = run(
        &["status", "--coordinator", &url, "--tls-ca", ca],
        dir.path(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("no sweeps"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // `localhost` is the certificate's other SAN: the name is verified, not just the chain.
    let by_name = url.replace("127.0.0.1", "localhost");
    let o = run(
        &["status", "--coordinator", &by_name, "--tls-ca", ca],
        dir.path(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));

    // No CA for an https:// URL: refused before connecting, saying what is missing.
    let o = run(&["status", "--coordinator", &url], dir.path(), &[]);
    assert_clean_failure(&o, "is an https:// coordinator: pass --tls-ca");
    // A CA that did not sign the server certificate: the handshake fails.
    let o = run(
        &[
            "status",
            "--coordinator",
            &url,
            "--tls-ca",
            pki.other_ca.to_str().unwrap(),
        ],
        dir.path(),
        &[],
    );
    assert_clean_failure(&o, "invalid peer certificate: UnknownIssuer");
    // Plain HTTP/2 to the TLS port fails as well (the server speaks only TLS)...
    let plain = url.replace("https://", "http://");
    let o = run(&["status", "--coordinator", &plain], dir.path(), &[]);
    // (hyper reports the closed connection on the first call; only its prefix is stable.)
    assert_clean_failure(&o, "error: ");
    // ...and a CA with an http:// URL is refused rather than silently ignored (which would
    // send the token in clear).
    let o = run(
        &["status", "--coordinator", &plain, "--tls-ca", ca],
        dir.path(),
        &[],
    );
    assert_clean_failure(&o, "is not an https:// URL");
    // A CA file that does not exist is named.
    let o = run(
        &[
            "status",
            "--coordinator",
            &url,
            "--tls-ca",
            "missing-ca.pem",
        ],
        dir.path(),
        &[],
    );
    assert_clean_failure(&o, "missing-ca.pem: cannot read");
    // A worker with a security misconfiguration fails at once, not after its connect patience
    // (60 s by default): retrying cannot fix a scheme/CA mismatch.
    let t0 = std::time::Instant::now();
    let o = run(
        &["worker", "--coordinator", &plain, "--tls-ca", ca],
        dir.path(),
        &[],
    );
    assert_clean_failure(&o, "is not an https:// URL");
    assert!(
        t0.elapsed() < Duration::from_secs(20),
        "worker took {:?} to give up",
        t0.elapsed()
    );
}

#[test]
fn tls_and_token_sweep_stores_every_point_once() {
    let dir = tempfile::tempdir().unwrap();
    let pki = write_pki(dir.path());
    let tok = dir.path().join("token");
    std::fs::write(&tok, "tls-s3cret\n").unwrap();
    let (mut c, url) = tls_coordinator(
        dir.path(),
        &pki,
        &["--token-file", tok.to_str().unwrap(), "--exit-when-done"],
    );
    assert!(url.starts_with("https://"), "{url}");
    let ca = pki.ca.to_str().unwrap();
    let tok = tok.to_str().unwrap();

    // TLS does not replace the token: over a verified channel a call without it is refused.
    let o = run(
        &["status", "--coordinator", &url, "--tls-ca", ca],
        dir.path(),
        &[],
    );
    assert_clean_failure(&o, "no token");
    let o = run(
        &["status", "--coordinator", &url, "--tls-ca", ca],
        dir.path(),
        &[("SWEEP_TOKEN", "wrong")],
    );
    assert_clean_failure(&o, "wrong token");

    // 2 × 3 × 2 × 1 = 12 points, submitted over TLS with the token from the environment.
    let g = write_grid(dir.path(), "tls", 1);
    assert_eq!(Grid::from_file(&g).unwrap().len(), 12);
    let o = run(
        &[
            "submit",
            g.to_str().unwrap(),
            "--coordinator",
            &url,
            "--detach",
            "--tls-ca",
            ca,
        ],
        dir.path(),
        &[("SWEEP_TOKEN", "tls-s3cret")],
    );
    assert!(o.status.success(), "{}", stderr(&o));

    // One worker, token from its file, computes them all over TLS.
    let mut w = Proc(
        Command::new(BIN)
            .args([
                "worker",
                "--coordinator",
                &url,
                "--slots",
                "1",
                "--patience-s",
                "20",
                "--tls-ca",
                ca,
                "--token-file",
                tok,
            ])
            .current_dir(dir.path())
            .env_remove("SWEEP_TOKEN")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let (ok, _, err) = wait_exit(&mut c, Duration::from_secs(40));
    assert!(ok, "{err}");
    assert!(err.contains("12/12 done"), "{err}");
    assert!(err.contains(" 0 failed, 0 leases lost"), "{err}");
    let (ok, _, werr) = wait_exit(&mut w, Duration::from_secs(15));
    assert!(ok, "worker: {werr}");
    assert_exactly_once(&g, &dir.path().join("results"));
}
