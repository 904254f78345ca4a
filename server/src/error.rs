//! Errors of the service: a bad field in a request, and the one error type of the HTTP surface.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;

use hemoflux_jobs::field::FieldError;

/// Everything an HTTP handler can answer other than success. Internal errors are logged and answered
/// with a generic message: their details never reach the client.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// 400/422: a bad request, naming the field.
    #[error("{0}")]
    BadRequest(FieldError),
    /// 401: missing or wrong bearer token.
    #[error("unauthorized")]
    Unauthorized,
    /// 403: a request from elsewhere than the coordinator's own address (its `Host` or `Origin`),
    /// naming the header.
    #[error("{header}: {reason}")]
    Forbidden {
        /// The header.
        header: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// 405: the route exists, not with this method.
    #[error("method not allowed on this route")]
    MethodNotAllowed,
    /// 408: the body did not arrive within the body timeout.
    #[error("the request body did not arrive within {0:?}")]
    Timeout(std::time::Duration),
    /// 413: the body is larger than the limit, in bytes.
    #[error("the request body is larger than {0} bytes")]
    TooLarge(usize),
    /// 415: a mutating request whose body is not declared `application/json`.
    #[error("Content-Type: {0}")]
    UnsupportedMediaType(String),
    /// 404: no such sweep.
    #[error("{0} not found")]
    NotFound(String),
    /// 409: the lease is no longer this worker's, or the result is already in.
    #[error("{0}")]
    Conflict(String),
    /// 500: logged, never shown.
    #[error("internal error")]
    Internal(#[from] anyhow::Error),
}

impl From<FieldError> for ApiError {
    fn from(e: FieldError) -> Self {
        ApiError::BadRequest(e)
    }
}

impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        ApiError::Internal(e.into())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, body) = match &self {
            ApiError::BadRequest(f) => (
                StatusCode::UNPROCESSABLE_ENTITY,
                json!({ "error": f.to_string(), "field": f.field }),
            ),
            ApiError::Unauthorized => (
                StatusCode::UNAUTHORIZED,
                json!({ "error": "missing or wrong bearer token" }),
            ),
            ApiError::Forbidden { header, .. } => (
                StatusCode::FORBIDDEN,
                json!({ "error": self.to_string(), "field": header }),
            ),
            ApiError::MethodNotAllowed => (
                StatusCode::METHOD_NOT_ALLOWED,
                json!({ "error": self.to_string() }),
            ),
            ApiError::Timeout(_) => (
                StatusCode::REQUEST_TIMEOUT,
                json!({ "error": self.to_string(), "field": "body" }),
            ),
            ApiError::TooLarge(_) => (
                StatusCode::PAYLOAD_TOO_LARGE,
                json!({ "error": self.to_string(), "field": "body" }),
            ),
            ApiError::UnsupportedMediaType(_) => (
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                json!({ "error": self.to_string(), "field": "Content-Type" }),
            ),
            ApiError::NotFound(what) => (
                StatusCode::NOT_FOUND,
                json!({ "error": format!("{what} not found") }),
            ),
            ApiError::Conflict(msg) => (StatusCode::CONFLICT, json!({ "error": msg })),
            ApiError::Internal(e) => {
                tracing::error!(error = %e, "internal error");
                (
                    StatusCode::INTERNAL_SERVER_ERROR,
                    json!({ "error": "internal error" }),
                )
            }
        };
        (status, Json(body)).into_response()
    }
}
