/*
 * The entry points of mpsflow into hypre (built only with the `hypre` feature): conjugate
 * gradients preconditioned by one BoomerAMG V-cycle, on one process
 * (mpsflow_hypre_pcg_boomeramg, MPI_COMM_SELF) or across the ranks of a communicator
 * (mpsflow_hypre_pcg_boomeramg_across, feature `mpi`: each rank holds a contiguous block of
 * global rows).
 *
 * The matrix comes in compressed rows with 32-bit column indices and is handed to hypre
 * through its IJ interface; hypre builds its own ParCSR copy and its own AMG hierarchy
 * for every call (the PPE's matrix changes every step). MPI is initialised on the first
 * call (MPI_THREAD_SERIALIZED: the caller serialises calls, which may come from any
 * thread) and finalised at process exit when this file initialised it; where the caller
 * initialised MPI (rsmpi, feature `mpi`) the caller finalises it.
 */
#include <mpi.h>
#include <stdlib.h>
#include <HYPRE.h>
#include <HYPRE_parcsr_ls.h>
#include <HYPRE_krylov.h>

static int mpsflow_mpi_started = 0;

static void mpsflow_mpi_finalize(void) {
    int finalized = 0;
    MPI_Finalized(&finalized);
    if (!finalized) {
        HYPRE_Finalize();
        MPI_Finalize();
    }
}

/* 0 on success, otherwise the MPI or hypre error code. */
static int mpsflow_hypre_start(void) {
    if (mpsflow_mpi_started) {
        return 0;
    }
    int initialised = 0;
    MPI_Initialized(&initialised);
    if (!initialised) {
        int provided = 0;
        int rc = MPI_Init_thread(NULL, NULL, MPI_THREAD_SERIALIZED, &provided);
        if (rc != MPI_SUCCESS) {
            return rc;
        }
        atexit(mpsflow_mpi_finalize);
    }
    int rc = HYPRE_Init();
    if (rc != 0) {
        return rc;
    }
    mpsflow_mpi_started = 1;
    return 0;
}

/* An assembled ParCSR vector of this rank's n values, rows first..first+n-1 (row_ids holds
 * them); *ij receives its IJ handle. */
static HYPRE_ParVector mpsflow_hypre_vector(MPI_Comm comm, int first, int n, const int *row_ids,
                                            const double *values, HYPRE_IJVector *ij) {
    HYPRE_ParVector par;
    HYPRE_IJVectorCreate(comm, first, first + n - 1, ij);
    HYPRE_IJVectorSetObjectType(*ij, HYPRE_PARCSR);
    HYPRE_IJVectorInitialize(*ij);
    HYPRE_IJVectorSetValues(*ij, n, row_ids, values);
    HYPRE_IJVectorAssemble(*ij);
    HYPRE_IJVectorGetObject(*ij, (void **)&par);
    return par;
}

/*
 * Solves A x = b to ||b - A x|| <= tol ||b|| (two-norm over all ranks of comm), x holding the
 * initial guess. This rank holds the n global rows first..first+n-1 (row_ids holds them) and
 * their values of b and x; rows: row_len[i] entries of row i in (cols, vals, global column
 * numbers), rows one after the other. strong_threshold is BoomerAMG's theta. Returns 0 on
 * success, a negative value when MPI or hypre failed to start, or hypre's error flag of the solve (1 also when
 * the iteration cap was reached before the tolerance); iterations, the final relative
 * residual and the seconds spent in the setup (the copy into hypre and the AMG hierarchy)
 * are written in every case where the solve ran.
 */
static int mpsflow_hypre_pcg_on(MPI_Comm comm, int first, int n, const int *row_len,
                                const int *row_ids, const int *cols, const double *vals,
                                const double *b, double *x, double tol, int max_iterations,
                                double strong_threshold, int *iterations,
                                double *relative_residual, double *setup_seconds) {
    if (mpsflow_hypre_start() != 0) {
        return -1;
    }
    double t0 = MPI_Wtime();
    HYPRE_IJMatrix ij_a;
    HYPRE_IJVector ij_b, ij_x;
    HYPRE_ParCSRMatrix a;
    HYPRE_ParVector pb, px;

    HYPRE_IJMatrixCreate(comm, first, first + n - 1, first, first + n - 1, &ij_a);
    HYPRE_IJMatrixSetObjectType(ij_a, HYPRE_PARCSR);
    HYPRE_IJMatrixSetRowSizes(ij_a, row_len);
    HYPRE_IJMatrixInitialize(ij_a);
    HYPRE_IJMatrixSetValues(ij_a, n, (int *)row_len, row_ids, cols, vals);
    HYPRE_IJMatrixAssemble(ij_a);
    HYPRE_IJMatrixGetObject(ij_a, (void **)&a);

    pb = mpsflow_hypre_vector(comm, first, n, row_ids, b, &ij_b);
    px = mpsflow_hypre_vector(comm, first, n, row_ids, x, &ij_x);

    HYPRE_Solver pcg, amg;
    HYPRE_ParCSRPCGCreate(comm, &pcg);
    HYPRE_PCGSetTol(pcg, tol);
    HYPRE_PCGSetAbsoluteTol(pcg, 0.0);
    HYPRE_PCGSetMaxIter(pcg, max_iterations);
    HYPRE_PCGSetTwoNorm(pcg, 1);
    HYPRE_PCGSetPrintLevel(pcg, 0);

    HYPRE_BoomerAMGCreate(&amg);
    HYPRE_BoomerAMGSetCoarsenType(amg, 10);   /* HMIS */
    HYPRE_BoomerAMGSetInterpType(amg, 6);     /* extended+i */
    HYPRE_BoomerAMGSetPMaxElmts(amg, 4);
    HYPRE_BoomerAMGSetStrongThreshold(amg, strong_threshold);
    HYPRE_BoomerAMGSetRelaxType(amg, 6);      /* symmetric hybrid Gauss-Seidel: SPD for CG */
    HYPRE_BoomerAMGSetNumSweeps(amg, 1);
    HYPRE_BoomerAMGSetMaxIter(amg, 1);        /* one V-cycle per CG iteration */
    HYPRE_BoomerAMGSetTol(amg, 0.0);
    HYPRE_BoomerAMGSetPrintLevel(amg, 0);
    HYPRE_PCGSetPrecond(pcg, (HYPRE_PtrToSolverFcn)HYPRE_BoomerAMGSolve,
                        (HYPRE_PtrToSolverFcn)HYPRE_BoomerAMGSetup, amg);

    HYPRE_ParCSRPCGSetup(pcg, a, pb, px);
    *setup_seconds = MPI_Wtime() - t0;
    int rc = HYPRE_ParCSRPCGSolve(pcg, a, pb, px);
    HYPRE_PCGGetNumIterations(pcg, iterations);
    HYPRE_PCGGetFinalRelativeResidualNorm(pcg, relative_residual);
    HYPRE_IJVectorGetValues(ij_x, n, row_ids, x);
    HYPRE_ClearAllErrors();

    HYPRE_BoomerAMGDestroy(amg);
    HYPRE_ParCSRPCGDestroy(pcg);
    HYPRE_IJVectorDestroy(ij_x);
    HYPRE_IJVectorDestroy(ij_b);
    HYPRE_IJMatrixDestroy(ij_a);
    return rc;
}

/* On one process: row_ids holds 0..n-1 (see mpsflow_hypre_pcg_on). */
int mpsflow_hypre_pcg_boomeramg(int n, const int *row_len, const int *row_ids, const int *cols,
                                const double *vals, const double *b, double *x, double tol,
                                int max_iterations, double strong_threshold, int *iterations,
                                double *relative_residual, double *setup_seconds) {
    return mpsflow_hypre_pcg_on(MPI_COMM_SELF, 0, n, row_len, row_ids, cols, vals, b, x, tol,
                                max_iterations, strong_threshold, iterations, relative_residual,
                                setup_seconds);
}

/* Across the ranks of comm, this rank holding global rows first..first+n-1 (row_ids holds
 * them; see mpsflow_hypre_pcg_on). Every rank of comm calls it, n = 0 allowed. */
int mpsflow_hypre_pcg_boomeramg_across(MPI_Comm comm, int first, int n, const int *row_len,
                                       const int *row_ids, const int *cols, const double *vals,
                                       const double *b, double *x, double tol,
                                       int max_iterations, double strong_threshold,
                                       int *iterations, double *relative_residual,
                                       double *setup_seconds) {
    return mpsflow_hypre_pcg_on(comm, first, n, row_len, row_ids, cols, vals, b, x, tol,
                                max_iterations, strong_threshold, iterations, relative_residual,
                                setup_seconds);
}
