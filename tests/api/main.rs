//! Integration tests: the real server on a random port, a real SQLite file, real HTTP.

mod abuse;
mod authz;
mod browser;
mod cli;
mod corpus;
mod credentials;
mod datasets;
mod eyelink;
mod fixtures;
mod health;
mod helpers;
mod inference;
mod jobs;
mod labels;
mod migrations;
mod models;
mod openapi;
mod participants;
mod questionnaires;
mod readme;
mod recordings;
mod scenes;
mod sessions;
mod studies;
mod synth;
mod videos;
