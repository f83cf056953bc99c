# The long suite: the learning checks of 10-20 s each (on 2 shared cores), the longest of the learning tests.
# CTest gives them the label `long` (cmake/gtest_suites.cmake); scripts/test.sh (CI) leaves them out and
# `ctest --test-dir build -L long` runs them. A name that matches no test is ignored: keep it in step when renaming.
set(MSOL_LONG_TESTS
  Learning.MsolOnTaxiImprovesTheTrainingReturnClearlyWithinASmallBudget
  Learning.MsolWithPpoOnTaxiLearnsWithinASmallBudget
  Learning.MsolGaussianOptionsWithPpoOnPointBanditsTransferFasterThanFlatA2cLearns
  Learning.HardOptionsWithPrimitivesLearnWhereUntrainedHardOptionsCannot
  MlshLearning.MovingBanditsTrainingReturnRisesWellAboveRandomWithinASmallBudget
  OptionCriticLearning.TaxiTrainingReturnRisesClearlyWithinASmallBudget
  Chaos.RandomKillsOfALaunchOrItsRunsEndInTheTablesOfAnUninterruptedLaunch
  Distributed.OverFiveSeedsTwoRanksAndOneProcessEndAtStatisticallyEqualReturns
)
