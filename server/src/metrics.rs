//! Prometheus metrics, kept per server instance and rendered in the text
//! exposition format (version 0.0.4) on `/metrics`.
//!
//! Hand-written rather than through a global recorder so that several
//! servers in one process (tests) keep separate numbers. Queue depth is not
//! counted here: `/metrics` reads it from the database at scrape time, so it
//! is right after a restart too.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::time::Duration;

/// Upper bounds of the HTTP latency buckets, seconds.
const HTTP_BUCKETS_S: [f64; 12] = [
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 5.0,
];

/// Upper bounds of the job duration buckets, seconds.
const JOB_BUCKETS_S: [f64; 10] = [
    1.0, 5.0, 15.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0,
];

#[derive(Debug, Clone, Default)]
struct Histogram {
    /// Cumulative counts per bucket of the matching bounds array.
    buckets: Vec<u64>,
    count: u64,
    sum: f64,
}

impl Histogram {
    fn observe(&mut self, bounds: &[f64], value: f64) {
        if self.buckets.is_empty() {
            self.buckets = vec![0; bounds.len()];
        }
        for (bucket, bound) in self.buckets.iter_mut().zip(bounds) {
            if value <= *bound {
                *bucket += 1;
            }
        }
        self.count += 1;
        self.sum += value;
    }

    fn render(&self, out: &mut String, name: &str, labels: &str, bounds: &[f64]) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (bucket, bound) in self.buckets.iter().zip(bounds) {
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{bound}\"}} {bucket}");
        }
        let _ = writeln!(
            out,
            "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {}",
            self.count
        );
        let braces = if labels.is_empty() {
            String::new()
        } else {
            format!("{{{labels}}}")
        };
        let _ = writeln!(out, "{name}_sum{braces} {}", self.sum);
        let _ = writeln!(out, "{name}_count{braces} {}", self.count);
    }
}

#[derive(Debug, Default)]
struct Inner {
    /// (method, route, status) → requests.
    http_requests: BTreeMap<(String, String, u16), u64>,
    /// route → latency histogram.
    http_latency: BTreeMap<String, Histogram>,
    /// final state → job run duration histogram.
    job_durations: BTreeMap<&'static str, Histogram>,
    /// Job runs started (including re-runs after retries and crashes).
    job_starts: u64,
}

/// Counters and histograms of one server.
#[derive(Debug, Default)]
pub struct Metrics {
    inner: Mutex<Inner>,
}

/// Jobs per state, read from the database when `/metrics` is scraped.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct QueueGauges {
    /// `(state, count)` for every state.
    pub jobs_by_state: Vec<(&'static str, u64)>,
}

impl Metrics {
    /// Records one finished HTTP request. `route` is the matched route
    /// template (`/v1/jobs/{id}`), never the raw path, to bound cardinality.
    pub fn record_http(&self, method: &str, route: &str, status: u16, latency: Duration) {
        let Ok(mut inner) = self.inner.lock() else {
            return;
        };
        *inner
            .http_requests
            .entry((method.to_owned(), route.to_owned(), status))
            .or_default() += 1;
        inner
            .http_latency
            .entry(route.to_owned())
            .or_default()
            .observe(&HTTP_BUCKETS_S, latency.as_secs_f64());
    }

    /// Records one job run that ended in `state` after `duration`.
    pub fn record_job(&self, state: &'static str, duration: Duration) {
        if let Ok(mut inner) = self.inner.lock() {
            inner
                .job_durations
                .entry(state)
                .or_default()
                .observe(&JOB_BUCKETS_S, duration.as_secs_f64());
        }
    }

    /// Records that a worker started a job run.
    pub fn record_job_start(&self) {
        if let Ok(mut inner) = self.inner.lock() {
            inner.job_starts += 1;
        }
    }

    /// The exposition text, with the queue gauges read at scrape time.
    pub fn render(&self, queue: &QueueGauges) -> String {
        let mut out = String::new();
        out.push_str("# HELP omomo_jobs Jobs by state (queue depth is state=\"queued\").\n");
        out.push_str("# TYPE omomo_jobs gauge\n");
        for (state, count) in &queue.jobs_by_state {
            let _ = writeln!(out, "omomo_jobs{{state=\"{state}\"}} {count}");
        }
        let Ok(inner) = self.inner.lock() else {
            return out;
        };
        out.push_str("# HELP omomo_job_starts_total Job runs started by this process.\n");
        out.push_str("# TYPE omomo_job_starts_total counter\n");
        let _ = writeln!(out, "omomo_job_starts_total {}", inner.job_starts);
        out.push_str("# HELP omomo_job_duration_seconds Wall time of job runs by final state.\n");
        out.push_str("# TYPE omomo_job_duration_seconds histogram\n");
        for (state, h) in &inner.job_durations {
            h.render(
                &mut out,
                "omomo_job_duration_seconds",
                &format!("state=\"{state}\""),
                &JOB_BUCKETS_S,
            );
        }
        out.push_str("# HELP omomo_http_requests_total HTTP requests by route and status.\n");
        out.push_str("# TYPE omomo_http_requests_total counter\n");
        for ((method, route, status), n) in &inner.http_requests {
            let _ = writeln!(
                out,
                "omomo_http_requests_total{{method=\"{method}\",route=\"{}\",status=\"{status}\"}} {n}",
                escape(route)
            );
        }
        out.push_str("# HELP omomo_http_request_duration_seconds HTTP latency by route.\n");
        out.push_str("# TYPE omomo_http_request_duration_seconds histogram\n");
        for (route, h) in &inner.http_latency {
            h.render(
                &mut out,
                "omomo_http_request_duration_seconds",
                &format!("route=\"{}\"", escape(route)),
                &HTTP_BUCKETS_S,
            );
        }
        out
    }
}

/// Escapes a label value (backslash, quote, newline).
fn escape(value: &str) -> String {
    value
        .replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_cumulative_buckets_counts_and_gauges() {
        let m = Metrics::default();
        m.record_http("GET", "/v1/jobs/{id}", 200, Duration::from_micros(700));
        m.record_http("GET", "/v1/jobs/{id}", 200, Duration::from_millis(30));
        m.record_http("GET", "/v1/jobs/{id}", 404, Duration::from_secs(10));
        m.record_job("succeeded", Duration::from_secs(20));
        let text = m.render(&QueueGauges {
            jobs_by_state: vec![("queued", 3), ("running", 1)],
        });
        assert!(text.contains("omomo_jobs{state=\"queued\"} 3\n"), "{text}");
        assert!(text.contains(
            "omomo_http_requests_total{method=\"GET\",route=\"/v1/jobs/{id}\",status=\"200\"} 2\n"
        ));
        let r = "route=\"/v1/jobs/{id}\"";
        assert!(text.contains(&format!(
            "omomo_http_request_duration_seconds_bucket{{{r},le=\"0.0005\"}} 0\n"
        )));
        assert!(text.contains(&format!(
            "omomo_http_request_duration_seconds_bucket{{{r},le=\"0.001\"}} 1\n"
        )));
        assert!(text.contains(&format!(
            "omomo_http_request_duration_seconds_bucket{{{r},le=\"0.05\"}} 2\n"
        )));
        assert!(text.contains(&format!(
            "omomo_http_request_duration_seconds_bucket{{{r},le=\"+Inf\"}} 3\n"
        )));
        assert!(text.contains(&format!(
            "omomo_http_request_duration_seconds_count{{{r}}} 3\n"
        )));
        assert!(
            text.contains("omomo_job_duration_seconds_bucket{state=\"succeeded\",le=\"30\"} 1\n")
        );
        assert!(
            text.contains("omomo_job_duration_seconds_bucket{state=\"succeeded\",le=\"15\"} 0\n")
        );
    }
}
