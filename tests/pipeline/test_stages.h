// Small real stages for exercising the runner: they write files from their
// parameters and inputs, so caching and invalidation can be observed.
#pragma once

#include <cctype>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "percept/core/atomic_file.h"
#include "percept/pipeline/runner.h"
#include "percept/pipeline/stage.h"

namespace percept::pipeline::testing {

inline int& RunCount(const std::string& type) {
  static std::map<std::string, int> counts;
  return counts[type];
}

// "emit": writes text.txt = params.text; produces kind "text".
// "upper": reads the text input, writes it upper-cased; produces "text".
// "join": see below. "fail": always fails. "cancel": requests cancellation midway.
inline StageRegistry TestRegistry() {
  StageRegistry r;
  StageDef emit;
  emit.type = "emit";
  emit.module = "test";
  emit.summary = "writes a text";
  emit.params = {ParamSpec::String("text", "hello").Doc("what to write"),
                 ParamSpec::Int("count", 1).Range(1, 10).Doc("repetitions"),
                 ParamSpec::Double("ratio", 0.8).Range(0, 1).Doc("a ratio"),
                 ParamSpec::Path("dir", PathKind::kAny).Doc("a path, resolved")};
  emit.outputs = {{"text", "text.txt"}};
  emit.run = [](StageContext& ctx) {
    ++RunCount("emit");
    std::string out;
    for (int i = 0; i < ctx.params()["count"].get<int>(); ++i) out += ctx.params()["text"].get<std::string>();
    PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/text.txt", out));
    ctx.AddOutput("text", "text.txt");
    ctx.metrics()["chars"] = out.size();
    return Status::Ok();
  };
  (void)r.Register(emit);

  StageDef upper;
  upper.type = "upper";
  upper.module = "test";
  upper.summary = "upper-cases a text";
  upper.inputs = {{"text", true, "the text"}};
  upper.outputs = {{"text", "text.txt"}};
  upper.run = [](StageContext& ctx) {
    ++RunCount("upper");
    PERCEPT_ASSIGN_OR_RETURN(std::string in, ReadFile(ctx.InputPath("text")));
    for (char& c : in) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/text.txt", in));
    ctx.AddOutput("text", "text.txt");
    ctx.Publish("text.txt", "final.txt");
    return Status::Ok();
  };
  (void)r.Register(upper);

  // "join": the latest text (or `input:`), then the text of the entry named
  // by `second`: two inputs of one kind.
  StageDef join;
  join.type = "join";
  join.module = "test";
  join.summary = "concatenates two texts";
  join.params = {ParamSpec::String("second", "").Doc("entry whose text comes second")};
  join.inputs = {{"text", true, "the first text"},
                 {"text", true, "the second text", "second", "second"}};
  join.outputs = {{"text", "text.txt"}};
  join.run = [](StageContext& ctx) {
    PERCEPT_ASSIGN_OR_RETURN(std::string a, ReadFile(ctx.InputPath("text")));
    PERCEPT_ASSIGN_OR_RETURN(std::string b, ReadFile(ctx.InputPath("second")));
    PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/text.txt", a + b));
    ctx.AddOutput("text", "text.txt");
    return Status::Ok();
  };
  (void)r.Register(join);

  StageDef fail;
  fail.type = "fail";
  fail.module = "test";
  fail.summary = "writes a partial file, then fails";
  fail.inputs = {{"text", false, "optional"}};
  fail.outputs = {{"text", "never"}};
  fail.run = [](StageContext& ctx) {
    std::ofstream(ctx.output_dir() + "/partial.txt") << "half";
    return FailedPrecondition("this stage always fails");
  };
  (void)r.Register(fail);

  StageDef cancel;
  cancel.type = "cancel";
  cancel.module = "test";
  cancel.summary = "is interrupted midway";
  cancel.outputs = {{"text", "never"}};
  cancel.run = [](StageContext& ctx) {
    std::ofstream(ctx.output_dir() + "/partial.txt") << "half";
    RequestCancel();
    return ctx.Tick();
  };
  (void)r.Register(cancel);
  return r;
}

}  // namespace percept::pipeline::testing
