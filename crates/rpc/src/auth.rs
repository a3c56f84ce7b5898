//! Shared-token authentication and TLS configuration.
//!
//! The coordinator listens on 127.0.0.1 by default. Any other address requires a token
//! (env `SWEEP_TOKEN` or a token file); every call must then carry
//! `authorization: Bearer <token>`. Calls without it, or with a wrong one, are refused with
//! `Unauthenticated` and logged with the peer's address.

use crate::RpcError;
use std::net::SocketAddr;
use std::path::Path;
use tonic::{Request, Status};

/// The metadata key carrying the token.
pub const AUTH_HEADER: &str = "authorization";

/// Reads a token from a file (surrounding whitespace ignored; empty refused).
pub fn read_token_file(path: &Path) -> Result<String, RpcError> {
    let t = std::fs::read_to_string(path).map_err(|e| {
        RpcError::Security(format!("{}: cannot read token file: {e}", path.display()))
    })?;
    let t = t.trim().to_string();
    if t.is_empty() {
        return Err(RpcError::Security(format!(
            "{}: token file is empty",
            path.display()
        )));
    }
    Ok(t)
}

/// The token from `--token-file` if given, else from env `SWEEP_TOKEN` (if set and non-empty).
pub fn token_from(file: Option<&Path>) -> Result<Option<String>, RpcError> {
    if let Some(f) = file {
        return read_token_file(f).map(Some);
    }
    Ok(std::env::var("SWEEP_TOKEN")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty()))
}

/// Whether a listen address is loopback only (no token needed).
pub fn is_loopback(addr: &SocketAddr) -> bool {
    addr.ip().is_loopback()
}

/// Refuses a non-loopback listen address without a token.
pub fn check_listen(addr: &SocketAddr, token: Option<&str>) -> Result<(), RpcError> {
    if !is_loopback(addr) && token.is_none() {
        return Err(RpcError::Security(format!(
            "listening on {addr} (not loopback) requires a shared token: set SWEEP_TOKEN or pass --token-file"
        )));
    }
    Ok(())
}

fn ct_eq(a: &[u8], b: &[u8]) -> bool {
    // Constant time in the token's content (the length is not secret).
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Server-side check: passes everything when no token is configured.
#[derive(Clone)]
pub struct ServerAuth {
    expected: Option<String>,
}

impl ServerAuth {
    /// A checker for `token` (None: no check, loopback only).
    pub fn new(token: Option<String>) -> ServerAuth {
        ServerAuth {
            expected: token.map(|t| format!("Bearer {t}")),
        }
    }
}

impl tonic::service::Interceptor for ServerAuth {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        let Some(expected) = &self.expected else {
            return Ok(req);
        };
        let got = req.metadata().get(AUTH_HEADER).map(|v| v.as_bytes());
        match got {
            Some(g) if ct_eq(g, expected.as_bytes()) => Ok(req),
            other => {
                let peer = req
                    .remote_addr()
                    .map(|a| a.to_string())
                    .unwrap_or_else(|| "unknown peer".into());
                let why = if other.is_some() {
                    "wrong token"
                } else {
                    "no token"
                };
                tracing::warn!(peer = %peer, "rejected unauthenticated call: {why}");
                Err(Status::unauthenticated(format!(
                    "{why}: this coordinator requires its shared token"
                )))
            }
        }
    }
}

/// Client-side: adds the token to every call.
#[derive(Clone)]
pub struct ClientAuth {
    header: Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>,
}

impl ClientAuth {
    /// Carries `token` (None: nothing added).
    pub fn new(token: Option<&str>) -> Result<ClientAuth, RpcError> {
        let header = match token {
            Some(t) => Some(format!("Bearer {t}").parse().map_err(|_| {
                RpcError::Security("the token has characters not allowed in a header".into())
            })?),
            None => None,
        };
        Ok(ClientAuth { header })
    }
}

impl tonic::service::Interceptor for ClientAuth {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        if let Some(h) = &self.header {
            req.metadata_mut().insert(AUTH_HEADER, h.clone());
        }
        Ok(req)
    }
}

/// TLS files of a coordinator.
#[derive(Clone, Debug)]
pub struct ServerTls {
    /// PEM certificate chain.
    pub cert: std::path::PathBuf,
    /// PEM private key.
    pub key: std::path::PathBuf,
}

impl ServerTls {
    pub(crate) fn config(&self) -> Result<tonic::transport::ServerTlsConfig, RpcError> {
        let read = |p: &Path| {
            std::fs::read(p)
                .map_err(|e| RpcError::Security(format!("{}: cannot read: {e}", p.display())))
        };
        let id = tonic::transport::Identity::from_pem(read(&self.cert)?, read(&self.key)?);
        Ok(tonic::transport::ServerTlsConfig::new().identity(id))
    }
}

/// TLS for a client: the CA that signed the coordinator's certificate.
pub(crate) fn client_tls(
    ca: &Path,
    domain: &str,
) -> Result<tonic::transport::ClientTlsConfig, RpcError> {
    let pem = std::fs::read(ca)
        .map_err(|e| RpcError::Security(format!("{}: cannot read: {e}", ca.display())))?;
    Ok(tonic::transport::ClientTlsConfig::new()
        .ca_certificate(tonic::transport::Certificate::from_pem(pem))
        .domain_name(domain.to_string()))
}
