// Tests for percept/core/status.h: exit codes, StatusOr, and the
// PERCEPT_RETURN_IF_ERROR / PERCEPT_ASSIGN_OR_RETURN macros.
#include "percept/core/status.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

namespace percept {
namespace {

TEST(StatusTest, DefaultIsOk) {
  const Status s;
  EXPECT_TRUE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kOk);
  EXPECT_TRUE(s.message().empty());
  EXPECT_TRUE(Status::Ok().ok());
  EXPECT_EQ(s.ToString(), "ok");
}

TEST(StatusTest, HelpersSetCodeAndMessage) {
  const std::vector<std::pair<Status, StatusCode>> cases = {
      {InvalidArgument("m"), StatusCode::kInvalidArgument},
      {NotFound("m"), StatusCode::kNotFound},
      {ParseError("m"), StatusCode::kParseError},
      {IoError("m"), StatusCode::kIoError},
      {FailedPrecondition("m"), StatusCode::kFailedPrecondition},
      {Cancelled("m"), StatusCode::kCancelled},
      {Unimplemented("m"), StatusCode::kUnimplemented},
      {Internal("m"), StatusCode::kInternal},
  };
  for (const auto& [status, code] : cases) {
    EXPECT_FALSE(status.ok());
    EXPECT_EQ(status.code(), code);
    EXPECT_EQ(status.message(), "m");
  }
}

TEST(StatusTest, ExitCodeFor) {
  EXPECT_EQ(ExitCodeFor(Status::Ok()), 0);
  EXPECT_EQ(ExitCodeFor(InvalidArgument("bad flag")), 2);
  EXPECT_EQ(ExitCodeFor(Cancelled("SIGINT")), 130);
  EXPECT_EQ(ExitCodeFor(NotFound("x")), 1);
  EXPECT_EQ(ExitCodeFor(ParseError("x")), 1);
  EXPECT_EQ(ExitCodeFor(IoError("x")), 1);
  EXPECT_EQ(ExitCodeFor(FailedPrecondition("x")), 1);
  EXPECT_EQ(ExitCodeFor(Unimplemented("x")), 1);
  EXPECT_EQ(ExitCodeFor(Internal("x")), 1);
}

TEST(StatusTest, CodeNamesAreDistinct) {
  const StatusCode codes[] = {
      StatusCode::kOk,        StatusCode::kInvalidArgument,
      StatusCode::kNotFound,  StatusCode::kParseError,
      StatusCode::kIoError,   StatusCode::kFailedPrecondition,
      StatusCode::kCancelled, StatusCode::kUnimplemented,
      StatusCode::kInternal};
  std::vector<std::string> names;
  for (StatusCode c : codes) {
    const std::string name = StatusCodeName(c);
    EXPECT_FALSE(name.empty());
    for (const std::string& other : names) {
      EXPECT_NE(name, other);
    }
    names.push_back(name);
  }
  EXPECT_EQ(std::string(StatusCodeName(StatusCode::kOk)), "ok");
}

TEST(StatusTest, WithContextPrependsAndKeepsCode) {
  const Status s = ParseError("line 3: expected a number");
  const Status c = s.WithContext("while reading cameras.txt");
  EXPECT_EQ(c.code(), StatusCode::kParseError);
  EXPECT_EQ(c.message(),
            "while reading cameras.txt: line 3: expected a number");
  EXPECT_EQ(s.message(),
            "line 3: expected a number");  // the original is unchanged
  EXPECT_TRUE(Status::Ok().WithContext("anything").ok());
  EXPECT_TRUE(Status::Ok().WithContext("anything").message().empty());
}

TEST(StatusOrTest, HoldsValue) {
  StatusOr<std::string> v(std::string("hello"));
  ASSERT_TRUE(v.ok());
  EXPECT_TRUE(v.status().ok());
  EXPECT_EQ(v.value(), "hello");
  EXPECT_EQ(*v, "hello");
  EXPECT_EQ(v->size(), 5u);
  v.value() += "!";
  EXPECT_EQ(*v, "hello!");
  const std::string moved = std::move(v).value();
  EXPECT_EQ(moved, "hello!");
}

TEST(StatusOrTest, HoldsError) {
  StatusOr<int> e(NotFound("images/0001.jpg: no such file"));
  EXPECT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(e.status().message(), "images/0001.jpg: no such file");
}

TEST(StatusOrTest, OkStatusBecomesInternalError) {
  StatusOr<int> e(Status::Ok());
  EXPECT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kInternal);
}

TEST(StatusOrTest, MoveOnlyValue) {
  StatusOr<std::unique_ptr<int>> p(std::make_unique<int>(7));
  ASSERT_TRUE(p.ok());
  std::unique_ptr<int> owned = std::move(p).value();
  ASSERT_NE(owned, nullptr);
  EXPECT_EQ(*owned, 7);
}

// Helpers for the macros.
int g_calls = 0;

Status Step(bool fail, const std::string& what) {
  ++g_calls;
  return fail ? IoError(what + " failed") : Status::Ok();
}

StatusOr<int> Parse(const std::string& s) {
  ++g_calls;
  if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos) {
    return ParseError("'" + s + "' is not a number");
  }
  return std::stoi(s);
}

Status TwoSteps(bool fail_first, bool fail_second,
                std::vector<std::string>* trace) {
  PERCEPT_RETURN_IF_ERROR(Step(fail_first, "first"));
  trace->push_back("after first");
  PERCEPT_RETURN_IF_ERROR(Step(fail_second, "second"));
  trace->push_back("after second");
  return Status::Ok();
}

StatusOr<int> Sum(const std::string& a, const std::string& b) {
  PERCEPT_ASSIGN_OR_RETURN(const int x, Parse(a));
  PERCEPT_ASSIGN_OR_RETURN(int y, Parse(b));  // two uses in one function
  return x + y;
}

Status SumInto(const std::string& a, const std::string& b, int* out) {
  PERCEPT_ASSIGN_OR_RETURN(*out, Sum(a, b));  // assigns to an existing lvalue
  return Status::Ok();
}

StatusOr<std::unique_ptr<int>> MakeBox(int v) {
  if (v < 0) return InvalidArgument("negative");
  return std::make_unique<int>(v);
}

StatusOr<int> Unbox(int v) {
  PERCEPT_ASSIGN_OR_RETURN(std::unique_ptr<int> box, MakeBox(v));
  return *box * 2;
}

TEST(StatusMacrosTest, ReturnIfErrorContinuesOnOk) {
  g_calls = 0;
  std::vector<std::string> trace;
  EXPECT_TRUE(TwoSteps(false, false, &trace).ok());
  EXPECT_EQ(trace, std::vector<std::string>({"after first", "after second"}));
  EXPECT_EQ(g_calls, 2);  // each expression evaluated once
}

TEST(StatusMacrosTest, ReturnIfErrorPropagatesFirstError) {
  g_calls = 0;
  std::vector<std::string> trace;
  const Status s = TwoSteps(true, true, &trace);
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "first failed");
  EXPECT_TRUE(trace.empty());
  EXPECT_EQ(g_calls, 1);
}

TEST(StatusMacrosTest, ReturnIfErrorPropagatesSecondError) {
  std::vector<std::string> trace;
  const Status s = TwoSteps(false, true, &trace);
  EXPECT_EQ(s.message(), "second failed");
  EXPECT_EQ(trace, std::vector<std::string>({"after first"}));
}

TEST(StatusMacrosTest, AssignOrReturnAssigns) {
  g_calls = 0;
  StatusOr<int> s = Sum("40", "2");
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_EQ(*s, 42);
  EXPECT_EQ(g_calls, 2);
  int out = 0;
  ASSERT_TRUE(SumInto("1", "2", &out).ok());
  EXPECT_EQ(out, 3);
}

TEST(StatusMacrosTest, AssignOrReturnPropagates) {
  g_calls = 0;
  StatusOr<int> first = Sum("x", "2");
  ASSERT_FALSE(first.ok());
  EXPECT_EQ(first.status().code(), StatusCode::kParseError);
  EXPECT_EQ(first.status().message(), "'x' is not a number");
  EXPECT_EQ(g_calls, 1);  // the second Parse never ran

  StatusOr<int> second = Sum("1", "");
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().message(), "'' is not a number");

  int out = -5;
  const Status s = SumInto("1", "y", &out);
  EXPECT_EQ(s.code(), StatusCode::kParseError);
  EXPECT_EQ(out, -5);  // untouched on error
}

TEST(StatusMacrosTest, AssignOrReturnWithMoveOnlyType) {
  StatusOr<int> ok = Unbox(21);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(*ok, 42);
  StatusOr<int> bad = Unbox(-1);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ExitCodeFor(bad.status()), 2);
}

}  // namespace
}  // namespace percept
