//! Immutable representations: ETags per format, `If-None-Match` (304), cache headers and
//! `Content-Disposition` for results and figures.

use axum::body::Body;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::extract::{Format, PARQUET_MEDIA_TYPE};
use super::problem::ApiError;

/// Query of `GET /v1/jobs/{id}/result`.
#[derive(Debug, Deserialize)]
pub(super) struct FormatQuery {
    format: Option<String>,
}

impl FormatQuery {
    /// The `format` parameter.
    pub(super) fn format_str(&self) -> Option<&str> {
        self.format.as_deref()
    }
}

/// Whether `If-None-Match` names the entity tag `tag` (quoted), or `*`.
pub(super) fn if_none_match(headers: &HeaderMap, tag: &str) -> bool {
    headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.split(',')
                .any(|t| t.trim() == "*" || t.trim().trim_start_matches("W/") == tag)
        })
}

/// A representation of immutable data with the strong ETag `"tag"`: 200 with
/// `content_type`, or 304 on a matching If-None-Match; cached for a year either way.
pub(super) fn immutable_as(
    headers: &HeaderMap,
    tag: &str,
    content_type: &'static str,
    body: impl Into<Body>,
) -> Response {
    let tag = format!("\"{tag}\"");
    let matches = if_none_match(headers, &tag);
    let mut res = if matches {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        (StatusCode::OK, body.into()).into_response()
    };
    let h = res.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&tag) {
        h.insert(header::ETAG, v);
    }
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("private, max-age=31536000, immutable"),
    );
    if !matches {
        h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    }
    res
}

/// The entity tag of a result in `format` (without quotes).
pub(super) fn format_tag(etag: &str, format: Format) -> String {
    let suffix = if format == Format::Json {
        "json"
    } else {
        "parquet"
    };
    format!("{etag}-{suffix}")
}

/// Whether the client's `If-None-Match` already names the result in `format` (a 304).
pub(super) fn is_fresh(headers: &HeaderMap, etag: &str, format: Format) -> bool {
    if_none_match(headers, &format!("\"{}\"", format_tag(etag, format)))
}

/// A result in `format` ([`immutable_as`], varying by Accept; Parquet as an attachment);
/// `body` is called only when the client does not have it already.
pub(super) fn immutable(
    headers: &HeaderMap,
    etag: &str,
    format: Format,
    body: impl FnOnce() -> Result<Body, ApiError>,
    filename: &str,
) -> Result<Response, ApiError> {
    let ct = if format == Format::Json {
        "application/json"
    } else {
        PARQUET_MEDIA_TYPE
    };
    let tag = format_tag(etag, format);
    // A client that has it gets 304 without a render.
    let body = if is_fresh(headers, etag, format) {
        Body::empty()
    } else {
        body()?
    };
    let mut res = immutable_as(headers, &tag, ct, body);
    let not_modified = res.status() == StatusCode::NOT_MODIFIED;
    let h = res.headers_mut();
    h.insert(header::VARY, HeaderValue::from_static("Accept"));
    if !not_modified
        && format == Format::Parquet
        && let Ok(v) = HeaderValue::from_str(&attachment(&format!("{filename}.parquet")))
    {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(res)
}

/// `attachment` with `filename` as RFC 6266 has it: an ASCII fallback in a quoted string
/// (anything but letters, digits and `._-` replaced by `_`, so no quote, backslash,
/// semicolon or control character can end it early), and the exact name in
/// `filename*=UTF-8''…`, percent-encoded (RFC 8187).
pub(super) fn attachment(filename: &str) -> String {
    let safe = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-');
    let fallback: String = filename
        .chars()
        .map(|c| if safe(c) { c } else { '_' })
        .collect();
    let mut encoded = String::new();
    for b in filename.bytes() {
        if safe(char::from(b)) {
            encoded.push(char::from(b));
        } else {
            encoded.push_str(&format!("%{b:02X}"));
        }
    }
    format!("attachment; filename=\"{fallback}\"; filename*=UTF-8''{encoded}")
}
