//! Connecting to a coordinator.

use crate::auth::{client_tls, ClientAuth};
use crate::pb::sweep_client::SweepClient;
use crate::{RpcError, MAX_MESSAGE_BYTES};
use std::path::PathBuf;
use std::time::Duration;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, Endpoint};

/// A connected client that carries the token on every call.
pub type Client = SweepClient<InterceptedService<Channel, ClientAuth>>;

/// How to reach a coordinator.
#[derive(Clone, Debug, Default)]
pub struct ConnectOptions {
    /// `http://host:port` or `https://host:port`.
    pub url: String,
    /// Shared token.
    pub token: Option<String>,
    /// CA certificate (PEM) for `https://` coordinators.
    pub tls_ca: Option<PathBuf>,
}

/// Connects (with keepalive, so a dead coordinator is noticed).
pub async fn connect(opts: &ConnectOptions) -> Result<Client, RpcError> {
    let mut ep = Endpoint::from_shared(opts.url.clone())
        .map_err(|e| RpcError::Protocol(format!("bad coordinator URL {:?}: {e}", opts.url)))?
        .connect_timeout(Duration::from_secs(5))
        .tcp_nodelay(true)
        .http2_keep_alive_interval(Duration::from_secs(10))
        .keep_alive_timeout(Duration::from_secs(20))
        .keep_alive_while_idle(true);
    // tonic decides TLS by the URL's scheme alone: an `http://` URL with a CA would silently
    // connect in clear (sending the token unencrypted), and an `https://` URL without one fails
    // with an opaque "HTTPS without TLS enabled". Both are configuration mistakes: say so.
    let https = ep.uri().scheme_str() == Some("https");
    match (&opts.tls_ca, https) {
        (Some(ca), true) => {
            let host = ep.uri().host().unwrap_or("localhost").to_string();
            ep = ep.tls_config(client_tls(ca, &host)?)?;
        }
        (None, true) => {
            return Err(RpcError::Security(format!(
                "{} is an https:// coordinator: pass --tls-ca with the CA certificate (PEM) that signed its certificate",
                opts.url
            )))
        }
        (Some(ca), false) => {
            return Err(RpcError::Security(format!(
                "--tls-ca {} was given but {} is not an https:// URL: the connection would not be encrypted",
                ca.display(),
                opts.url
            )))
        }
        (None, false) => {}
    }
    let ch = ep.connect().await?;
    let auth = ClientAuth::new(opts.token.as_deref())?;
    Ok(SweepClient::with_interceptor(ch, auth)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES))
}
