#!/bin/bash
# The per-phase profile of docs/benchmarks.md: callgrind instruction counts
# (inclusive) of one load and of one tick, from bt_scaling's `profile` mode.
# usage: docs/profile_bt_phases.sh [SHAPE N]   (after `cargo bench --bench bt_scaling --no-run`)
set -e
bin=$(ls -t target/release/deps/bt_scaling-* | grep -v '\.d$' | head -1)
sh=${1:-flat}; n=${2:-10000}
fns='bt_scaling::load$|xml_read::parse_document$|xml_read::Parser::open$|xml_read::Parser::close$|Reader<R>::read_event_impl$|span::LineIndex::span$|schema::builtin$|engine::build::build_tree$|validate::validate$|build::Builder::add$|drop_in_place<moa_console::bt::model::Document>$|drop_in_place<moa_console::bt::engine::Tree>$|Tree::tick_exactly_once$|drain_events|script::eval|__rust_alloc$|__rust_dealloc$'
for what in load tick_on tick_off; do
  out=$(mktemp)
  valgrind --tool=callgrind --callgrind-out-file="$out" "$bin" profile $what $sh $n 2 >/dev/null 2>&1
  echo "== $what $sh $n (2 reps; per rep = half)"
  callgrind_annotate --inclusive=yes "$out" 2>/dev/null | sed -E 's/ \[.*//; s/\?\?\?://' | grep -E "$fns" | awk '{gsub(",","",$1); printf "%12.0f  %s\n", $1/2, $NF}'
  rm -f "$out"
done
