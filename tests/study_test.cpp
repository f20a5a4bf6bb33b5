#include "engarde/simulation/study.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include <nlohmann/json.hpp>

#include "engarde/report/run_output.hpp"
#include "engarde/report/study_output.hpp"
#include "cli_support.hpp"
#include "engarde/io/scenario.hpp"
#include "engarde/simulation/attack_generator.hpp"
#include "engarde/simulation/simulator.hpp"
#include "study_support.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

// A short study: 2 generated attacks x 2 variants, 150 ms of simulation each.
const std::string kSmallStudy = R"(
name = "small"
scenario = "example1.toml"
set = ["sim.end_ms=150", "camera.noise_px=1", "controller.max_cpu_time_ms=20000"]
[attacks]
kind = "generated"
count = 2
seed = 3
)" + test::variant_tables({{"static", {"defender.mode=static"}}, {"rhc", {}}});

StudySpec small_study() { return test::study_from_text(kSmallStudy); }

TEST(AttackGenerator, AttacksReachTargetsUndefended) {
  AttackGeneratorOptions o;
  o.count = 5;
  o.seed = 11;
  const Scenario& base = test::example1();
  const auto attacks = generate_attacks(base, o);
  ASSERT_EQ(attacks.size(), 5u);
  for (const auto& a : attacks) {
    Scenario s = base;
    s.attack = a;
    s.sim.end = 0.35;
    const auto hit = undefended_hit_time(s);
    ASSERT_TRUE(hit.has_value());
    EXPECT_GE(*hit, o.hit_min);
    EXPECT_LE(*hit, o.hit_max);
    for (int i = 0; i < kJoints; ++i) EXPECT_LE(std::abs(a[0].qdot[i]), base.scene.attacker.model.qdot_max[i]);
  }
  // Deterministic in the seed, different across seeds.
  EXPECT_EQ(generate_attacks(base, o)[0][0].qdot, attacks[0][0].qdot);
  o.seed = 12;
  EXPECT_NE(generate_attacks(base, o)[0][0].qdot, attacks[0][0].qdot);
}

TEST(Study, ExpandsAttacksTimesVariantsWithPairedSeeds) {
  const StudySpec spec = small_study();
  const auto runs = expand_study(spec);
  ASSERT_EQ(runs.size(), 4u);
  EXPECT_EQ(runs[0].scenario.defender.mode, DefenderMode::kStatic);
  EXPECT_EQ(runs[1].scenario.defender.mode, DefenderMode::kRhc);
  // Both variants of one attack share the attack and its noise seed; attacks differ.
  EXPECT_EQ(runs[0].scenario.attack[0].qdot, runs[1].scenario.attack[0].qdot);
  EXPECT_EQ(runs[0].scenario.camera.seed, runs[1].scenario.camera.seed);
  EXPECT_NE(runs[0].scenario.camera.seed, runs[2].scenario.camera.seed);
  // The perturbed replays' offsets likewise: paired within an attack, independent across them.
  EXPECT_EQ(runs[0].scenario.sim.replay_seed, runs[1].scenario.sim.replay_seed);
  EXPECT_NE(runs[0].scenario.sim.replay_seed, runs[2].scenario.sim.replay_seed);
  EXPECT_EQ(runs[0].scenario.camera.noise_px, 1.0);
}

TEST(Study, OneWorkerAndTwoWorkersGiveTheSameResults) {
  const auto runs = expand_study(small_study());
  StudyOptions one, two;
  one.jobs = 1;
  two.jobs = 2;
  const StudyOutcome a = run_study(runs, one), b = run_study(runs, two);
  ASSERT_EQ(a.records.size(), runs.size());
  ASSERT_EQ(b.records.size(), runs.size());
  for (size_t i = 0; i < runs.size(); ++i) {
    const RunMetrics &x = a.records[i].metrics, &y = b.records[i].metrics;
    EXPECT_EQ(a.records[i].error, "");
    EXPECT_EQ(x.outcome, y.outcome) << "run " << i;
    EXPECT_EQ(x.contact_time_ms, y.contact_time_ms) << "run " << i;
    EXPECT_EQ(x.hit_time_ms, y.hit_time_ms) << "run " << i;
    EXPECT_EQ(x.frames_both_seen, y.frames_both_seen) << "run " << i;
    EXPECT_EQ(x.rhc_ok, y.rhc_ok) << "run " << i;
    // Through JSON and back: exactly the same numbers (JSON keeps doubles round-trip exact).
    ASSERT_EQ(x.tip_error_samples_mm.size(), y.tip_error_samples_mm.size());
    for (size_t k = 0; k < x.tip_error_samples_mm.size(); ++k)
      EXPECT_DOUBLE_EQ(x.tip_error_samples_mm[k], y.tip_error_samples_mm[k]);
  }
}

TEST(StudyOutput, RecordsRoundTripAndSummaryCountsOutcomes) {
  const StudySpec spec = small_study();
  RunRecord r;
  r.index = 3;
  r.attack = 1;
  r.variant = 1;
  r.metrics.outcome = Outcome::kBlocked;
  r.metrics.contact_time_ms = 141.5;
  r.metrics.first_touch = TouchPoint{141.5, 220.0, 700.0};
  r.metrics.last_touch = TouchPoint{180.25, 90.5, 610.0};
  r.metrics.tip_error_samples_mm = {1.0, 2.0, 4.0};
  r.metrics.joint_error_samples_deg[2] = {0.5};
  r.metrics.servo_scale_median = 0.0625;
  r.metrics.servo_scaled_share = 0.75;
  r.metrics.servo_limiting_joint = 5;
  r.metrics.servo_limiting_share = 0.5;
  r.metrics.limit_computed = true;
  r.metrics.limit_earliest_block_ms = 70.25;
  r.metrics.reached_computed = true;
  r.metrics.reached_meet_ms = 101.5;
  r.metrics.reached_rollouts = 300;
  r.metrics.replays_computed = r.metrics.replays_reproduced = true;
  r.metrics.replays_samples = 40;
  r.metrics.replays_blocked = 31;
  r.metrics.replays_blocked_met = 31;
  r.metrics.replays_blocked_touch = TouchPoint{120.5, 300.0, 640.0};
  r.metrics.replays_other_met = 4;
  r.metrics.replays_segment_ms = 35.0;
  r.metrics.replays_faster = {Vec6(0.1, -0.2, 0.5, 0.0, 0.25, -0.125)};
  RunRecord back;
  std::string err;
  ASSERT_TRUE(record_from_json_line(record_to_json_line(r), &back, &err)) << err;
  EXPECT_EQ(back.index, 3);
  EXPECT_EQ(back.metrics.outcome, Outcome::kBlocked);
  EXPECT_EQ(back.metrics.contact_time_ms, 141.5);
  ASSERT_TRUE(back.metrics.first_touch && back.metrics.last_touch);
  EXPECT_EQ(back.metrics.first_touch->defender_mm, 220.0);
  EXPECT_EQ(back.metrics.last_touch->time_ms, 180.25);
  EXPECT_EQ(back.metrics.last_touch->attacker_mm, 610.0);
  EXPECT_DOUBLE_EQ(back.metrics.tip_error_mm.median, 2.0);
  EXPECT_EQ(back.metrics.servo_scale_median, 0.0625);
  EXPECT_EQ(back.metrics.servo_scaled_share, 0.75);
  EXPECT_EQ(back.metrics.servo_limiting_joint, 5);
  EXPECT_EQ(back.metrics.servo_limiting_share, 0.5);
  EXPECT_EQ(back.metrics.limit_earliest_block_ms, 70.25);
  EXPECT_TRUE(back.metrics.reached_computed);
  EXPECT_EQ(back.metrics.reached_meet_ms, 101.5);
  EXPECT_EQ(back.metrics.reached_rollouts, 300);
  EXPECT_TRUE(back.metrics.replays_computed && back.metrics.replays_reproduced);
  EXPECT_EQ(back.metrics.replays_samples, 40);
  EXPECT_EQ(back.metrics.replays_blocked, 31);
  EXPECT_EQ(back.metrics.replays_blocked_met, 31);
  ASSERT_TRUE(back.metrics.replays_blocked_touch.has_value());
  EXPECT_EQ(back.metrics.replays_blocked_touch->defender_mm, 300.0);
  EXPECT_EQ(back.metrics.replays_other_met, 4);
  EXPECT_FALSE(back.metrics.replays_other_touch.has_value());
  ASSERT_EQ(back.metrics.replays_faster.size(), 1u);
  EXPECT_EQ(back.metrics.replays_faster[0], r.metrics.replays_faster[0]);
  EXPECT_EQ(back.metrics.replays_segment_ms, 35.0);
  EXPECT_FALSE(record_from_json_line("{\"index\": 1", &back, &err));
  const std::string summary = study_summary_json(spec, {r}, 4, true);
  EXPECT_NE(summary.find("\"blocked\": 1"), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"interrupted\": true"), std::string::npos);
}

// The study summary's hit_after_meeting: the runs hit after the blades met, and where the blades
// last met in them; blocked runs and hits without a touch are not among them.
TEST(StudyOutput, SummarySaysWhereTheBladesLastMetInTheRunsHitAfterMeeting) {
  const StudySpec spec = small_study();
  std::vector<RunRecord> records(4);
  const Outcome outcomes[4] = {Outcome::kHit, Outcome::kHit, Outcome::kBlocked, Outcome::kHit};
  const double defender_mm[4] = {90.0, 150.0, 20.0, 0.0};
  for (int k = 0; k < 4; ++k) {
    records[k].index = k;
    records[k].attack = k;
    records[k].variant = 0;
    records[k].metrics.outcome = outcomes[k];
    if (k < 3) records[k].metrics.last_touch = TouchPoint{100.0 + k, defender_mm[k], 600.0 + 100.0 * k};
    if (k < 3) records[k].metrics.contact_time_ms = 100.0;
    if (k != 2) records[k].metrics.hit_time_ms = k == 0 ? 120.0 : k == 1 ? 190.0 : 200.0;
  }
  const nlohmann::json j = nlohmann::json::parse(study_summary_json(spec, records, 4, false));
  const nlohmann::json& h = j.at("variants").at(0).at("hit_after_meeting");
  EXPECT_EQ(h.at("runs"), 2);
  EXPECT_EQ(h.at("last_touch_defender_mm").at("count"), 2);
  EXPECT_DOUBLE_EQ(h.at("last_touch_defender_mm").at("median").get<double>(), 120.0);
  EXPECT_DOUBLE_EQ(h.at("last_touch_attacker_mm").at("max").get<double>(), 700.0);
  // How the hits ended: run 0 hit 20 ms after the first touch (too late), run 1 90 ms after it
  // (slid past), run 3 without a meeting.
  EXPECT_EQ(h.at("within_ms_of_first_touch"), 30.0);
  EXPECT_EQ(h.at("hit_within"), 1);
  EXPECT_EQ(j.at("variants").at(0).at("hit_without_meeting"), 1);
  const std::string table = study_report(spec, records, 4);
  EXPECT_NE(table.find("    hit after the blades met: 2 (1 of them within 30 ms of the first touch, 1 later; 1 hit "
                       "without a meeting); they last met 120 mm up the defender's blade, 650 mm up the "
                       "attacker's (medians)\n"),
            std::string::npos)
      << table;
}

// The defender servo's scale per variant: summary.json's servo_scale_median spreads the runs'
// medians, the table's line gives their median and the joint that set the scale in most runs;
// a variant with no physics run (no scale) has neither.
TEST(StudyOutput, TheDefenderServosScaleIsSummedUpPerVariant) {
  StudySpec spec = small_study();
  std::vector<RunRecord> records(4);
  const double scale[3] = {0.04, 0.05, 0.2};
  const int joint[3] = {5, 5, 3};
  for (int k = 0; k < 4; ++k) {
    records[k].index = k;
    records[k].attack = k;
    records[k].variant = k < 3 ? 0 : 1;
    records[k].metrics.outcome = Outcome::kHit;
    if (k < 3) records[k].metrics.servo_scale_median = scale[k], records[k].metrics.servo_limiting_joint = joint[k];
  }
  const nlohmann::json j = nlohmann::json::parse(study_summary_json(spec, records, 4, false));
  EXPECT_EQ(j.at("variants").at(0).at("servo_scale_median").at("count"), 3);
  EXPECT_DOUBLE_EQ(j.at("variants").at(0).at("servo_scale_median").at("median").get<double>(), 0.05);
  EXPECT_TRUE(j.at("variants").at(1).at("servo_scale_median").is_null());
  const std::string table = study_report(spec, records, 4);
  EXPECT_NE(table.find("defender servo: a median 0.050 of the acceleration asked before the blades met; "
                       "joint 5 set it in 2 of 3 runs"),
            std::string::npos)
      << table;
  EXPECT_EQ(table.find("defender servo", table.find("defender servo") + 1), std::string::npos);
}

// engarde study --set: a study key changes the study; a scenario key applies to every run, after
// the study's and the variant's settings (so it wins over both); a bad one names itself.
TEST(StudySpec, ACommandLineScenarioKeyAppliesToEveryRunLast) {
  const std::string text = std::string(kSmallStudy) +
                           "[[variant]]\nname = \"own\"\nset = [\"sim.reach_samples=3\"]\n";
  const StudySpec spec =
      test::study_from_text(text, {{"sim.reach_samples", "16"}, {"attacks.count", "2"}});
  EXPECT_EQ(spec.generator.count, 2);
  ASSERT_GE(spec.variants.size(), 2u);
  for (const StudyVariant& v : spec.variants) {
    ASSERT_FALSE(v.set.empty());
    EXPECT_EQ(v.set.back().key, "sim.reach_samples");
  }
  const std::vector<StudyRun> runs = expand_study(spec);
  ASSERT_FALSE(runs.empty());
  for (const StudyRun& r : runs) EXPECT_EQ(r.scenario.sim.reach_samples, 16) << spec.variants[r.variant].name;
  try {
    test::study_from_text(kSmallStudy, {{"sim.reach_sample", "16"}});
    ADD_FAILURE() << "a misspelt scenario key loaded";
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("sim.reach_sample"), std::string::npos) << e.what();
  }
}

// The one-command search per variant (sim.reach_samples): summary.json's `reached` counts the
// runs searched and met, spreads the meeting after the limit and the contact after the meeting;
// the table says the same; a variant with no search has neither.
TEST(StudyOutput, TheOneCommandMeetingIsSummedUpPerVariant) {
  StudySpec spec = small_study();
  std::vector<RunRecord> records(4);
  for (int k = 0; k < 4; ++k) {
    records[k].index = k;
    records[k].attack = k;
    records[k].variant = k < 3 ? 0 : 1;
    RunMetrics& m = records[k].metrics;
    m.outcome = Outcome::kBlocked;
    m.limit_computed = m.limit_blockable = true;
    m.limit_earliest_block_ms = 60.0 + k;
    m.contact_time_ms = 150.0 + 10 * k;
    if (k < 3) {
      m.reached_computed = true;
      m.reached_rollouts = 100;
      if (k < 2) m.reached_meet_ms = 100.0 + 20 * k;  // 40 and 59 ms after the limit
    }
  }
  const nlohmann::json j = nlohmann::json::parse(study_summary_json(spec, records, 4, false));
  const nlohmann::json& r = j.at("variants").at(0).at("reached");
  EXPECT_EQ(r.at("runs"), 3);
  EXPECT_EQ(r.at("met"), 2);
  EXPECT_DOUBLE_EQ(r.at("after_limit_ms").at("median").get<double>(), 49.5);
  EXPECT_DOUBLE_EQ(r.at("contact_after_ms").at("median").get<double>(), 45.0);  // 50 and 40
  EXPECT_TRUE(j.at("variants").at(1).at("reached").is_null());
  const std::string table = study_report(spec, records, 4);
  EXPECT_NE(table.find("one command: met the blade in 2 of 3 attacks, a median 49.5 ms after the limit; "
                       "this defender met it a median 45.0 ms later"),
            std::string::npos)
      << table;
  EXPECT_EQ(table.find("one command", table.find("one command") + 1), std::string::npos);
}

// How far the slack rung's plans miss the constraints (RhcSummary::slack): one sample per solve
// that ended on that rung, none for the others; in the run's summary.json and report, in its
// record, and pooled per variant in the study's summary.json.
TEST(StudyOutput, TheSlackRungsMissIsReportedPerRunAndPerVariant) {
  RunResult r;
  const RhcStatus statuses[] = {RhcStatus::kOptimal, RhcStatus::kSlack, RhcStatus::kSlack, RhcStatus::kShifted,
                                RhcStatus::kSlack};
  const double slacks[] = {0.0, 12.5, 300.0, 0.0, 40.0};
  for (int k = 0; k < 5; ++k) {
    CycleRecord& c = r.cycles.emplace_back();
    c.step.planned = true;
    c.step.controller.status = statuses[k];
    c.step.controller.slack = slacks[k];
  }
  const RunMetrics m = compute_metrics(r);
  EXPECT_EQ(m.rhc_slack, 3);
  EXPECT_EQ(m.rhc_slack_samples_mm, (std::vector<double>{12.5, 300.0, 40.0}));
  EXPECT_DOUBLE_EQ(m.rhc_slack_mm.median, 40.0);
  EXPECT_DOUBLE_EQ(m.rhc_slack_mm.max, 300.0);
  const Scenario s = test::example1();
  const nlohmann::json j = nlohmann::json::parse(summary_json(s, m));
  EXPECT_DOUBLE_EQ(j.at("solves").at("slack_mm").at("median").get<double>(), 40.0);
  EXPECT_NE(run_report(s, m).find("slack rung misses by         median 40.0 mm, max 300.0 mm"), std::string::npos)
      << run_report(s, m);
  RunRecord rec;
  rec.metrics = m;
  RunRecord back;
  std::string err;
  ASSERT_TRUE(record_from_json_line(record_to_json_line(rec), &back, &err)) << err;
  EXPECT_EQ(back.metrics.rhc_slack_samples_mm, m.rhc_slack_samples_mm);
  const StudySpec spec = small_study();
  std::vector<RunRecord> records(2, back);
  records[1].index = 1;
  records[1].attack = 1;
  records[1].metrics.rhc_slack_samples_mm = {1000.0};
  const nlohmann::json sj = nlohmann::json::parse(study_summary_json(spec, records, 2, false));
  const nlohmann::json& slack = sj.at("variants").at(0).at("solves").at("slack_mm");
  EXPECT_EQ(slack.at("count"), 4);
  EXPECT_DOUBLE_EQ(slack.at("median").get<double>(), 170.0);  // 12.5, 40, 300, 1000
  EXPECT_DOUBLE_EQ(slack.at("max").get<double>(), 1000.0);
}

// The perturbed replays per variant (sim.replay_samples): summary.json's `replays` spreads the
// share of each run's replays that blocked, for the blocks and for the other runs, counts the
// fragile blocks, the other runs some replay blocked and the runs not reproduced; the table
// says the same; a variant with no replays has neither.
TEST(StudyOutput, ThePerturbedReplaysAreSummedUpPerVariant) {
  StudySpec spec = small_study();
  std::vector<RunRecord> records(5);
  const int blocked_replays[] = {36, 12, 0, 8, 40};  // of 40
  for (int k = 0; k < 5; ++k) {
    records[k].index = k;
    records[k].attack = k;
    records[k].variant = k < 4 ? 0 : 1;
    RunMetrics& m = records[k].metrics;
    m.outcome = k < 2 ? Outcome::kBlocked : Outcome::kHit;
    if (k < 4) {
      m.replays_computed = true;
      m.replays_reproduced = k != 3;
      m.replays_samples = 40;
      m.replays_blocked = blocked_replays[k];
    }
  }
  // Run 0's blocking replays met the blade earlier and further up the defender's blade, nearer
  // the attacker's base; run 1 has too few blocking replays that met it to compare.
  records[0].metrics.replays_blocked_met = 36;
  records[0].metrics.replays_blocked_touch = TouchPoint{100.0, 300.0, 600.0};
  records[0].metrics.replays_other_met = 4;
  records[0].metrics.replays_other_touch = TouchPoint{110.0, 200.0, 700.0};
  records[1].metrics.replays_blocked_met = 2;
  records[1].metrics.replays_blocked_touch = TouchPoint{100.0, 300.0, 600.0};
  records[1].metrics.replays_other_met = 20;
  records[1].metrics.replays_other_touch = TouchPoint{90.0, 400.0, 500.0};
  const nlohmann::json j = nlohmann::json::parse(study_summary_json(spec, records, 5, false));
  const nlohmann::json& r = j.at("variants").at(0).at("replays");
  EXPECT_EQ(r.at("runs"), 4);
  EXPECT_EQ(r.at("not_reproduced"), 1);
  EXPECT_DOUBLE_EQ(r.at("blocked_runs_share_blocked").at("median").get<double>(), 0.6);  // 0.9, 0.3
  EXPECT_EQ(r.at("blocked_runs_under_half"), 1);
  EXPECT_DOUBLE_EQ(r.at("other_runs_share_blocked").at("median").get<double>(), 0.1);  // 0, 0.2
  EXPECT_EQ(r.at("other_runs_with_a_block"), 1);
  EXPECT_EQ(r.at("meetings").at("runs"), 1);
  EXPECT_EQ(r.at("meetings").at("blocked_earlier"), 1);
  EXPECT_EQ(r.at("meetings").at("blocked_further_up_defender"), 1);
  EXPECT_EQ(r.at("meetings").at("blocked_further_up_attacker"), 0);
  EXPECT_TRUE(j.at("variants").at(1).at("replays").is_null());
  const std::string table = study_report(spec, records, 5);
  EXPECT_NE(table.find("perturbed replays (40 per run): the 2 blocks keep a median 60 % of their replays blocked "
                       "(1 under half); 1 of the 2 other runs have a replay that blocks (a median 10 % of their "
                       "replays); in the 1 run in which 3 or more replays met the blade and blocked and as many "
                       "met it and did not, the blocking ones met it earlier in 1, further up the defender's blade "
                       "in 1, further up the attacker's in 0 (medians); WARNING: 1 run not reproduced"),
            std::string::npos)
      << table;
  // One other run: said in the singular, with its own share.
  const std::vector<RunRecord> one_other(records.begin(), records.begin() + 3);
  EXPECT_NE(study_report(spec, one_other, 3).find("; the 1 other run has no replay that blocks (0 % of its replays)"),
            std::string::npos)
      << study_report(spec, one_other, 3);
  EXPECT_EQ(table.find("perturbed replays", table.find("perturbed replays") + 1), std::string::npos);
  const std::string csv = runs_csv(spec, records);
  EXPECT_NE(csv.find(",replays_blocked_fraction,error\n"), std::string::npos);
  EXPECT_NE(csv.find(",0.900000,"), std::string::npos) << csv;
}

// The replays' offset effect over a variant's runs (OffsetEffect): per stretch and joint, the
// mean over the runs that blocked and over the others, its t, in summary.json and the table.
TEST(StudyOutput, TheReplaysOffsetEffectIsAveragedOverRunsWithItsT) {
  StudySpec spec = small_study();
  // Twelve blocked runs: joint 3 in the first stretch at 0.3, 0.5, 0.4, ... (mean 0.4, standard
  // error 0.1 * sqrt(8 / 11) / sqrt(12)); joint 1 in the second at 0.1, -0.1, 0 (t 0). Ten of
  // them have a third stretch, too few to report. Nine missed runs: fewer than
  // kOffsetEffectMinRuns, so nothing is reported for them.
  const double j3[] = {0.3, 0.5, 0.4}, j1[] = {0.1, -0.1, 0.0};
  std::vector<RunRecord> records(21);
  for (int k = 0; k < 21; ++k) {
    records[k].index = records[k].attack = k;
    RunMetrics& m = records[k].metrics;
    m.outcome = k < 12 ? Outcome::kBlocked : Outcome::kHit;
    m.replays_computed = m.replays_reproduced = true;
    m.replays_samples = 40;
    m.replays_blocked = 20;
    m.replays_segment_ms = 35.0;
    Vec6 first = Vec6::Zero(), second = Vec6::Zero();
    first[2] = j3[k % 3];
    second[0] = j1[k % 3];
    m.replays_faster = {first, second};
    if (k < 9) m.replays_faster.push_back(Vec6::Constant(1.0));
  }
  ASSERT_EQ(kOffsetEffectMinRuns, 10);
  const nlohmann::json j = nlohmann::json::parse(study_summary_json(spec, records, 21, false));
  const nlohmann::json& f = j.at("variants").at(0).at("replays").at("faster");
  const nlohmann::json& b = f.at("blocked_runs");
  ASSERT_EQ(b.size(), 2u);  // the third stretch: 9 runs
  EXPECT_EQ(b.at(0).at("runs"), 12);
  EXPECT_EQ(b.at(0).at("from_ms"), 0.0);
  EXPECT_EQ(b.at(1).at("to_ms"), 70.0);
  EXPECT_NEAR(b.at(0).at("mean").at(2).get<double>(), 0.4, 1e-12);
  const double se = std::sqrt(4 * 2 * 0.01 / 11.0 / 12.0);
  EXPECT_NEAR(b.at(0).at("t").at(2).get<double>(), 0.4 / se, 1e-9);
  EXPECT_NEAR(b.at(1).at("t").at(0).get<double>(), 0.0, 1e-12);
  EXPECT_TRUE(f.at("other_runs").empty());
  const std::string table = study_report(spec, records, 21);
  char words[200];
  std::snprintf(words, sizeof words, "; in the blocked runs the blocking replays drove faster J3 0-35 ms +0.40 (t %.1f)\n",
                0.4 / se);
  EXPECT_NE(table.find(words), std::string::npos) << table;
  EXPECT_EQ(table.find("in the other runs the blocking"), std::string::npos);
  // A joint that never differs is not named.
  for (RunRecord& r : records) r.metrics.replays_faster[0][2] = 0.0;
  EXPECT_NE(study_report(spec, records, 21).find("drove faster none 3 standard errors from zero"), std::string::npos);
}

// SPEC 6.2: a variant whose defender does not see (its mode set by the study or the variant,
// the last setting winning) and blocks more than 10 % of the attacks is flagged in the table and
// in summary.json; a baseline at the bound, and a defender that sees, are not.
TEST(StudyOutput, ABaselineThatBlocksMoreThanTenPercentIsFlagged) {
  StudySpec spec;
  spec.name = "bounds";
  spec.set = {{"defender.mode", "\"random\""}};
  const std::vector<std::pair<std::string, std::vector<Override>>> variants = {
      {"blind", {{"defender.mode", "\"blind\""}}},
      {"static", {{"defender.mode", "\"static\""}}},
      {"rhe", {{"defender.mode", "\"rhc\""}}},
      {"random", {}}};
  const int blocked[] = {3, 1, 9, 2};  // of 10 each
  std::vector<RunRecord> records;
  for (size_t v = 0; v < variants.size(); ++v) {
    spec.variants.push_back({variants[v].first, variants[v].second});
    for (int a = 0; a < 10; ++a) {
      RunRecord r;
      r.index = static_cast<int>(records.size());
      r.attack = a;
      r.variant = static_cast<int>(v);
      r.metrics.outcome = a < blocked[v] ? Outcome::kBlocked : Outcome::kHit;
      records.push_back(r);
    }
  }
  const std::string table = study_report(spec, records, 40);
  EXPECT_NE(table.find("warning: a blind defender blocks 30% of these attacks"), std::string::npos) << table;
  EXPECT_NE(table.find("warning: a random defender blocks 20% of these attacks"), std::string::npos) << table;
  size_t warnings = 0;
  for (size_t at = table.find("warning:"); at != std::string::npos; at = table.find("warning:", at + 1)) ++warnings;
  EXPECT_EQ(warnings, 2u) << table;

  const nlohmann::json j = nlohmann::json::parse(study_summary_json(spec, records, 40, false));
  const nlohmann::json& v = j.at("variants");
  EXPECT_EQ(v.at(0).at("baseline").at("mode"), "blind");
  EXPECT_TRUE(v.at(0).at("baseline").at("blocks_too_many").get<bool>());
  EXPECT_EQ(v.at(1).at("baseline").at("mode"), "static");
  EXPECT_FALSE(v.at(1).at("baseline").at("blocks_too_many").get<bool>());  // 10 %: at the bound
  EXPECT_FALSE(v.at(2).contains("baseline"));  // the variant's rhc overrides the study's random
  EXPECT_EQ(v.at(3).at("baseline").at("mode"), "random");  // the study's setting
  EXPECT_TRUE(v.at(3).at("baseline").at("blocks_too_many").get<bool>());
}

// runs.csv: one row per record under a header, every count in its named column.
TEST(StudyOutput, RunsCsvHasACountPerColumn) {
  const StudySpec spec = small_study();
  RunRecord r;
  r.attack = 1;
  r.variant = 1;
  r.metrics.outcome = Outcome::kHit;
  r.metrics.rhc_shifted = 2;
  r.metrics.est_failed = 5;
  r.metrics.est_diverged = 7;
  r.metrics.last_touch = TouchPoint{180.0, 90.5, 610.0};
  const std::string csv = runs_csv(spec, {r});
  const auto split = [](const std::string& line) {
    std::vector<std::string> cells;
    std::string cell;
    for (char c : line) {
      if (c == ',') {
        cells.push_back(cell);
        cell.clear();
      } else {
        cell += c;
      }
    }
    cells.push_back(cell);
    return cells;
  };
  const size_t nl = csv.find('\n');
  ASSERT_NE(nl, std::string::npos);
  const auto header = split(csv.substr(0, nl));
  const auto row = split(csv.substr(nl + 1, csv.find('\n', nl + 1) - nl - 1));
  ASSERT_EQ(header.size(), row.size()) << csv;
  const auto cell = [&](const std::string& name) {
    for (size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return row[i];
    return std::string("(no column ") + name + ")";
  };
  EXPECT_EQ(cell("outcome"), "hit");
  EXPECT_EQ(cell("rhc_shifted"), "2");
  EXPECT_EQ(cell("estimator_failed"), "5");
  EXPECT_EQ(cell("estimator_diverged"), "7");
  EXPECT_EQ(cell("attack"), "1");
  EXPECT_EQ(std::stod(cell("last_touch_defender_mm")), 90.5);
  EXPECT_EQ(std::stod(cell("last_touch_attacker_mm")), 610.0);
  EXPECT_EQ(std::stod(cell("last_touch_ms")), 180.0);
  EXPECT_EQ(cell("first_touch_defender_mm"), "");  // never met first: no number
}

// Every study shipped in examples/ loads and expands with every variant's settings valid (a
// typo in a `set` would only show when that variant ran); the generated ones cut to two attacks.
TEST(Study, EveryShippedStudyExpandsWithItsVariantsSettings) {
  int studies = 0;
  for (const auto& e : std::filesystem::directory_iterator(std::string(ENGARDE_SOURCE_DIR) + "/examples")) {
    if (e.path().extension() != ".toml") continue;
    const std::string text = test::example_text(e.path().filename().string());
    if (text.find("[[variant]]") == std::string::npos) continue;  // a scenario, not a study
    SCOPED_TRACE(e.path().string());
    std::vector<Override> cut;
    if (text.find("kind = \"generated\"") != std::string::npos) cut.push_back({"attacks.count", "2"});
    const StudySpec spec = load_study(e.path().string(), cut);
    const std::vector<StudyRun> runs = expand_study(spec);
    ASSERT_FALSE(spec.variants.empty());
    EXPECT_GT(runs.size(), 0u);
    EXPECT_EQ(runs.size() % spec.variants.size(), 0u);
    ++studies;
    if (e.path().filename() == "knobs_study.toml") {  // the knobs reach their runs
      int knob_runs = 0;
      for (const StudyRun& r : runs) {
        if (spec.variants[r.variant].name != "rhe, gamma_rate 30") continue;
        EXPECT_EQ(r.scenario.controller.gamma_rate, 30.0);
        ++knob_runs;
      }
      EXPECT_EQ(knob_runs, 2);
    }
  }
  EXPECT_GE(studies, 10);
}

// `engarde study --export INDEX` writes run INDEX's resolved scenario; `engarde run` on it gives
// the run the study made.
TEST(Study, ExportedRunReplaysTheStudysRun) {
  test::ScratchDir study_dir("export_study");
  const std::string path = test::write_study(study_dir / "small.toml", kSmallStudy);
  const StudySpec spec = load_study(path);
  const auto runs = expand_study(spec);
  test::ScratchDir dir("export");
  const int index = 3;  // attack 1, variant rhc
  const test::CliResult r =
      test::run_cli({"study", path, "--out", dir.path().string(), "--export", std::to_string(index)}, dir.path());
  const test::CliResult bad =
      test::run_cli({"study", path, "--out", dir.path().string(), "--export", "99"}, dir.path());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string file = (dir / ("run-" + std::to_string(index) + ".toml")).string();
  ASSERT_TRUE(std::filesystem::exists(file)) << r.out;
  const Scenario exported = load_scenario(file);
  ASSERT_EQ(exported.attack.size(), runs[index].scenario.attack.size());
  EXPECT_TRUE(exported.attack[0].qdot.isApprox(runs[index].scenario.attack[0].qdot, 1e-12));
  const RunMetrics a = run_one(runs[index], index).metrics;
  const RunMetrics b = compute_metrics(simulate(exported));
  EXPECT_EQ(a.outcome, b.outcome);
  EXPECT_EQ(a.frames_both_seen, b.frames_both_seen);
  EXPECT_EQ(a.rhc_ok, b.rhc_ok);
  // A run the study does not have is refused as bad input, with the valid range.
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("the study has runs 0..3"), std::string::npos) << bad.err;
}

TEST(StudyOutput, WilsonInterval) {
  const auto [lo, hi] = wilson95(10, 20);
  EXPECT_NEAR(lo, 0.2993, 1e-3);
  EXPECT_NEAR(hi, 0.7007, 1e-3);
  EXPECT_EQ(wilson95(0, 10).first, 0.0);
  EXPECT_LT(wilson95(0, 10).second, 0.31);
}

}  // namespace
}  // namespace engarde
